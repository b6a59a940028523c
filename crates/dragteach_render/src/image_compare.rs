//! Comparing a rendered image with a reference, under the one tolerance every golden test
//! (native or in the browser) uses.

use image::{Rgba, RgbaImage};

/// A pixel differs when any channel differs from the reference by more than this.
///
/// Why 8 (of 255): the same driver renders bit-identically run to run, but another driver,
/// LLVM version or backend rounds lighting and MSAA resolves differently by a few levels;
/// a lit surface that changes colour (a joint tinted by its limit, a force arrow changing
/// from yellow to red) moves by tens of levels.
pub const CHANNEL_TOLERANCE: u8 = 8;

/// The comparison fails when more than this share of pixels differ.
///
/// Why 0.5 %: rasterisation rules differ between drivers only on silhouette edges, a thin
/// band of pixels; at 320×256 this allows 409 pixels, while moving a link by a few degrees
/// changes thousands.
pub const MAX_DIFFERING_FRACTION: f64 = 0.005;

/// The result of comparing two images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// Pixels with a channel beyond [`CHANNEL_TOLERANCE`].
    pub differing_pixels: u64,
    /// Pixels compared.
    pub total_pixels: u64,
    /// The largest channel difference seen.
    pub max_channel_difference: u8,
    /// The images have different sizes (nothing else is compared).
    pub size_mismatch: bool,
}

impl Comparison {
    /// The share of differing pixels.
    pub fn differing_fraction(&self) -> f64 {
        if self.total_pixels == 0 {
            return if self.size_mismatch { 1.0 } else { 0.0 };
        }
        self.differing_pixels as f64 / self.total_pixels as f64
    }

    /// Whether the images match under the tolerance.
    pub fn passes(&self) -> bool {
        !self.size_mismatch && self.differing_fraction() <= MAX_DIFFERING_FRACTION
    }
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.size_mismatch {
            return write!(f, "the images differ in size");
        }
        write!(
            f,
            "{} of {} pixels ({:.3} %) differ by more than {} (allowed {:.3} %); largest \
             channel difference {}",
            self.differing_pixels,
            self.total_pixels,
            100.0 * self.differing_fraction(),
            CHANNEL_TOLERANCE,
            100.0 * MAX_DIFFERING_FRACTION,
            self.max_channel_difference
        )
    }
}

fn channel_difference(a: &Rgba<u8>, b: &Rgba<u8>) -> u8 {
    a.0.iter()
        .zip(b.0.iter())
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0)
}

/// Compares `actual` with `reference` pixel by pixel.
///
/// # Examples
/// ```
/// use dragteach_render::image_compare::compare;
/// let a = image::RgbaImage::from_pixel(64, 64, image::Rgba([10, 20, 30, 255]));
/// let mut b = a.clone();
/// b.put_pixel(3, 3, image::Rgba([200, 20, 30, 255]));
/// let c = compare(&b, &a);
/// assert_eq!(c.differing_pixels, 1);
/// assert!(c.passes());
/// ```
pub fn compare(actual: &RgbaImage, reference: &RgbaImage) -> Comparison {
    if actual.dimensions() != reference.dimensions() {
        return Comparison {
            differing_pixels: 0,
            total_pixels: 0,
            max_channel_difference: 0,
            size_mismatch: true,
        };
    }
    let mut differing_pixels = 0;
    let mut max_channel_difference = 0;
    for (a, r) in actual.pixels().zip(reference.pixels()) {
        let d = channel_difference(a, r);
        max_channel_difference = max_channel_difference.max(d);
        if d > CHANNEL_TOLERANCE {
            differing_pixels += 1;
        }
    }
    Comparison {
        differing_pixels,
        total_pixels: u64::from(actual.width()) * u64::from(actual.height()),
        max_channel_difference,
        size_mismatch: false,
    }
}

/// An image showing where two images of the same size differ: differing pixels in red
/// (brighter for larger differences), the rest a faded copy of the reference.
pub fn difference_image(actual: &RgbaImage, reference: &RgbaImage) -> RgbaImage {
    RgbaImage::from_fn(reference.width(), reference.height(), |x, y| {
        let r = reference.get_pixel(x, y);
        let faded = |c: u8| 192 + c / 4;
        let Some(a) = actual.get_pixel_checked(x, y) else {
            return Rgba([255, 0, 255, 255]);
        };
        let d = channel_difference(a, r);
        if d > CHANNEL_TOLERANCE {
            Rgba([128 + d / 2, 0, 0, 255])
        } else {
            Rgba([faded(r[0]), faded(r[1]), faded(r[2]), 255])
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(w: u32, h: u32, v: u8) -> RgbaImage {
        RgbaImage::from_pixel(w, h, Rgba([v, v, v, 255]))
    }

    #[test]
    fn identical_and_slightly_shifted_images_pass() {
        let a = flat(64, 32, 100);
        assert!(compare(&a, &a).passes());
        let b = flat(64, 32, 100 + CHANNEL_TOLERANCE);
        let c = compare(&b, &a);
        assert_eq!(c.differing_pixels, 0);
        assert!(c.passes());
    }

    #[test]
    fn too_many_differing_pixels_fail() {
        let a = flat(100, 100, 100);
        let mut b = a.clone();
        // 0.5 % of 10 000 pixels is 50: 50 pass, 51 fail.
        for i in 0..50 {
            b.put_pixel(i, 0, Rgba([255, 100, 100, 255]));
        }
        assert!(compare(&b, &a).passes());
        b.put_pixel(0, 1, Rgba([100, 100, 100 + CHANNEL_TOLERANCE + 1, 255]));
        let c = compare(&b, &a);
        assert!(!c.passes(), "{c}");
        assert_eq!(c.differing_pixels, 51);
        assert_eq!(c.max_channel_difference, 155);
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
    fn the_difference_image_marks_differing_pixels_red() {
        let a = flat(4, 4, 50);
        let mut b = a.clone();
        b.put_pixel(2, 1, Rgba([250, 50, 50, 255]));
        let d = difference_image(&b, &a);
        assert_eq!(d.get_pixel(2, 1), &Rgba([228, 0, 0, 255]));
        assert_eq!(d.get_pixel(0, 0), &Rgba([204, 204, 204, 255]));
    }
}
