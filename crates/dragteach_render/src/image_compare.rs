//! Comparing a rendered image with a reference, under the one tolerance every golden test
//! uses: NVIDIA's ꟻLIP, the perceptual difference wgpu's own image tests use, pixel by pixel.
//!
//! ꟻLIP gives each pixel an error between 0 (the same) and 1 (as different as black and
//! white), weighing colour and edges as a viewer sees them at a given distance: a silhouette
//! edge resolved a little differently scores low, a feature that is missing or moved scores
//! high over its whole area. The tolerance counts the pixels that score high.

use image::{Rgba, RgbaImage};

/// How the images are looked at: ꟻLIP's default, a 0.7 m wide 4K monitor seen from 0.7 m
/// (67 pixels per degree).
const PIXELS_PER_DEGREE: f32 = nv_flip::DEFAULT_PIXELS_PER_DEGREE;

/// A pixel differs visibly when its ꟻLIP error is above this.
///
/// The tolerance, in one place, from what lavapipe does (320×256 scenes of the arm; the test
/// `every_canvas_format_renders_the_same_image` and the figures it prints):
/// - the same driver renders bit-identically run to run: error 0 everywhere;
/// - the largest legitimate difference is an sRGB target's MSAA resolve in linear light,
///   which moves silhouette edges: channels up to 51 levels apart on 0.35 % of the pixels,
///   yet a largest ꟻLIP error of 0.26 (mean 0.005);
/// - a missing feature scores far above: without the force arrow, 301 pixels score above
///   0.4, up to 0.98 (the arrow covers 183 pixels; its outline counts too).
///
/// 0.4 is half as much again as the edge noise, and well below a missing feature's score.
pub const PIXEL_ERROR: f32 = 0.4;

/// The comparison fails when more pixels than this differ visibly: a tenth of the smallest
/// feature a golden image checks (the force arrow, 183 pixels at 320×256), so a missing or
/// displaced feature fails while an edge resolved differently here and there passes. The
/// noise above gives none.
pub const MAX_VISIBLE_PIXELS: u64 = 18;

/// The result of comparing two images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// Pixels whose ꟻLIP error is above [`PIXEL_ERROR`].
    pub visible_pixels: u64,
    /// Pixels compared.
    pub total_pixels: u64,
    /// The largest ꟻLIP error.
    pub max_error: f32,
    /// The mean ꟻLIP error.
    pub mean_error: f32,
    /// The largest difference of a colour channel, 0 to 255 (0: identical colours).
    pub max_channel_difference: u8,
    /// The images have different sizes (nothing else is compared).
    pub size_mismatch: bool,
}

impl Comparison {
    /// Whether the images match under the tolerance.
    pub fn passes(&self) -> bool {
        !self.size_mismatch && self.visible_pixels <= MAX_VISIBLE_PIXELS
    }
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.size_mismatch {
            return write!(f, "the images differ in size");
        }
        write!(
            f,
            "{} of {} pixels differ visibly (ꟻLIP error above {PIXEL_ERROR}; allowed \
             {MAX_VISIBLE_PIXELS}); largest error {:.3}, mean {:.5}; largest channel \
             difference {}",
            self.visible_pixels,
            self.total_pixels,
            self.max_error,
            self.mean_error,
            self.max_channel_difference
        )
    }
}

fn rgb(image: &RgbaImage) -> nv_flip::FlipImageRgb8 {
    let data: Vec<u8> = image.pixels().flat_map(|p| [p[0], p[1], p[2]]).collect();
    nv_flip::FlipImageRgb8::with_data(image.width(), image.height(), &data)
}

/// The ꟻLIP error of each pixel, row by row; `None` when the sizes differ.
fn flip_errors(actual: &RgbaImage, reference: &RgbaImage) -> Option<nv_flip::FlipImageFloat> {
    (actual.dimensions() == reference.dimensions())
        .then(|| nv_flip::flip(rgb(reference), rgb(actual), PIXELS_PER_DEGREE))
}

/// Compares `actual` with `reference` (colour; alpha is not compared).
///
/// # Examples
/// ```
/// use dragteach_render::image_compare::compare;
/// let a = image::RgbaImage::from_pixel(64, 64, image::Rgba([10, 20, 30, 255]));
/// let mut b = a.clone();
/// b.put_pixel(3, 3, image::Rgba([200, 20, 30, 255]));
/// let c = compare(&b, &a);
/// assert!(c.visible_pixels >= 1 && c.passes());
/// for x in 0..16 {
///     for y in 0..16 {
///         b.put_pixel(x, y, image::Rgba([200, 200, 30, 255]));
///     }
/// }
/// assert!(!compare(&b, &a).passes());
/// ```
pub fn compare(actual: &RgbaImage, reference: &RgbaImage) -> Comparison {
    let Some(errors) = flip_errors(actual, reference) else {
        return Comparison {
            visible_pixels: 0,
            total_pixels: 0,
            max_error: 1.0,
            mean_error: 1.0,
            max_channel_difference: 0,
            size_mismatch: true,
        };
    };
    let errors = errors.to_vec();
    let visible_pixels = errors.iter().filter(|e| **e > PIXEL_ERROR).count() as u64;
    let max_error = errors.iter().copied().fold(0.0, f32::max);
    let mean_error = if errors.is_empty() {
        0.0
    } else {
        errors.iter().map(|e| f64::from(*e)).sum::<f64>() / errors.len() as f64
    };
    let max_channel_difference = actual
        .pixels()
        .zip(reference.pixels())
        .flat_map(|(a, r)| (0..3).map(move |c| a[c].abs_diff(r[c])))
        .max()
        .unwrap_or(0);
    Comparison {
        visible_pixels,
        total_pixels: u64::from(actual.width()) * u64::from(actual.height()),
        max_error,
        mean_error: mean_error as f32,
        max_channel_difference,
        size_mismatch: false,
    }
}

/// An image showing where two images of the same size differ: the ꟻLIP error of each
/// pixel on ꟻLIP's "magma" scale (black none, through purple and orange, to pale yellow for
/// the most); magenta everywhere when the sizes differ.
pub fn difference_image(actual: &RgbaImage, reference: &RgbaImage) -> RgbaImage {
    let Some(errors) = flip_errors(actual, reference) else {
        return RgbaImage::from_pixel(
            reference.width(),
            reference.height(),
            Rgba([255, 0, 255, 255]),
        );
    };
    let colours = errors.apply_color_lut(&nv_flip::magma_lut()).to_vec();
    RgbaImage::from_fn(reference.width(), reference.height(), |x, y| {
        let i = 3 * (y as usize * reference.width() as usize + x as usize);
        Rgba([colours[i], colours[i + 1], colours[i + 2], 255])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(w: u32, h: u32, v: u8) -> RgbaImage {
        RgbaImage::from_pixel(w, h, Rgba([v, v, v, 255]))
    }

    /// `image` with a `side`×`side` square of `colour` at (x, y).
    fn with_square(image: &RgbaImage, x: u32, y: u32, side: u32, colour: [u8; 3]) -> RgbaImage {
        let mut out = image.clone();
        for dx in 0..side {
            for dy in 0..side {
                out.put_pixel(x + dx, y + dy, Rgba([colour[0], colour[1], colour[2], 255]));
            }
        }
        out
    }

    #[test]
    fn identical_and_slightly_shifted_images_pass() {
        let a = flat(64, 32, 100);
        let same = compare(&a, &a);
        assert!(same.passes() && same.visible_pixels == 0 && same.max_error == 0.0);
        // A few levels everywhere, as another driver's rounding would give.
        let c = compare(&flat(64, 32, 104), &a);
        assert_eq!(c.visible_pixels, 0, "{c}");
        assert_eq!(c.max_channel_difference, 4);
        assert!(c.passes());
    }

    #[test]
    fn a_missing_feature_fails_where_scattered_pixels_pass() {
        let background = flat(100, 100, 120);
        // A feature of 10×10 pixels, far fewer than any share-of-pixels tolerance would
        // notice (1 %), is visible.
        let feature = with_square(&background, 40, 40, 10, [230, 200, 40]);
        let c = compare(&background, &feature);
        assert!(!c.passes(), "{c}");
        assert!(
            c.visible_pixels > MAX_VISIBLE_PIXELS && c.max_error > 0.5,
            "{c}"
        );
        // A handful of isolated pixels (edge noise) is not.
        let mut speckled = background.clone();
        for i in 0..4 {
            speckled.put_pixel(10 + 20 * i, 10 + 20 * i, Rgba([170, 170, 170, 255]));
        }
        let c = compare(&speckled, &background);
        assert!(c.passes(), "{c}");
    }

    #[test]
    fn different_sizes_fail() {
        let c = compare(&flat(64, 32, 0), &flat(32, 64, 0));
        assert!(c.size_mismatch && !c.passes());
        assert_eq!(
            difference_image(&flat(1, 1, 0), &flat(2, 1, 0)).dimensions(),
            (2, 1)
        );
    }

    #[test]
    fn the_difference_image_is_dark_where_nothing_differs_and_bright_where_much_does() {
        let a = flat(32, 32, 50);
        let b = with_square(&a, 8, 8, 8, [250, 250, 250]);
        let d = difference_image(&b, &a);
        let brightness = |p: &Rgba<u8>| u32::from(p[0]) + u32::from(p[1]) + u32::from(p[2]);
        assert!(
            brightness(d.get_pixel(0, 0)) < 60,
            "{:?}",
            d.get_pixel(0, 0)
        );
        assert!(
            brightness(d.get_pixel(12, 12)) > 300,
            "{:?}",
            d.get_pixel(12, 12)
        );
    }
}
