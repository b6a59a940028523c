//! Off-screen rendering into an image, for golden tests and the command line.
//!
//! Picks the adapter the way wgpu's environment variables say (`WGPU_BACKEND`,
//! `WGPU_ADAPTER_NAME`, `WGPU_POWER_PREF`), so CI can pin the CPU Vulkan driver (lavapipe)
//! with `WGPU_BACKEND=vulkan`. The device is the surface's ([`crate::device::open_device`]):
//! WebGL2 downlevel limits, the same the browser gets.

use crate::camera::Camera;
use crate::device::open_device;
use crate::error::RenderError;
use crate::renderer::{Renderer, best_sample_count};
use crate::scene::Scene;

/// The default format of off-screen images: 8-bit RGBA, the renderer encoding sRGB itself.
pub const IMAGE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// The target formats [`OffscreenRenderer::with_format`] accepts: the 8-bit formats a
/// browser canvas or a window surface may have. Images come back as RGBA either way.
pub const SUPPORTED_FORMATS: [wgpu::TextureFormat; 4] = [
    wgpu::TextureFormat::Rgba8Unorm,
    wgpu::TextureFormat::Rgba8UnormSrgb,
    wgpu::TextureFormat::Bgra8Unorm,
    wgpu::TextureFormat::Bgra8UnormSrgb,
];

/// Rows of a texture-to-buffer copy must be a multiple of this many bytes.
const ROW_ALIGNMENT: u32 = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;

/// Which adapter an [`OffscreenRenderer`] draws with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum AdapterChoice {
    /// The adapter wgpu's environment variables name (`WGPU_ADAPTER_NAME`, `WGPU_BACKEND`,
    /// `WGPU_POWER_PREF`), else the default one: a GPU where there is one.
    #[default]
    FromEnv,
    /// A CPU (software) adapter only, such as lavapipe or llvmpipe, still restricted by
    /// `WGPU_BACKEND`: the same pixels on every machine, with or without a GPU. The golden
    /// tests use it.
    Software,
}

/// A device, a queue and a renderer for drawing scenes into images. Creating one costs tens
/// of milliseconds on a CPU driver; keep it to render many images.
#[derive(Debug)]
pub struct OffscreenRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter_info: wgpu::AdapterInfo,
    renderer: Renderer,
    last_submit_s: f64,
}

impl OffscreenRenderer {
    /// Finds an adapter (honouring wgpu's environment variables), opens a device with
    /// WebGL2 downlevel limits and builds the renderer, with 4× MSAA where supported,
    /// drawing into [`IMAGE_FORMAT`] textures.
    pub fn new() -> Result<Self, RenderError> {
        Self::with_format(IMAGE_FORMAT)
    }

    /// As [`OffscreenRenderer::new`], drawing into textures of `format`, one of
    /// [`SUPPORTED_FORMATS`] (to check that a canvas's format renders the same image).
    pub fn with_format(format: wgpu::TextureFormat) -> Result<Self, RenderError> {
        Self::with_options(AdapterChoice::FromEnv, format)
    }

    /// A renderer on the chosen adapter, drawing into textures of `format`, one of
    /// [`SUPPORTED_FORMATS`].
    pub fn with_options(
        adapter: AdapterChoice,
        format: wgpu::TextureFormat,
    ) -> Result<Self, RenderError> {
        if !SUPPORTED_FORMATS.contains(&format) {
            return Err(RenderError::UnsupportedFormat { format });
        }
        pollster::block_on(Self::new_async(adapter, format))
    }

    async fn new_async(
        choice: AdapterChoice,
        format: wgpu::TextureFormat,
    ) -> Result<Self, RenderError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = match choice {
            AdapterChoice::FromEnv => {
                wgpu::util::initialize_adapter_from_env_or_default(&instance, None).await
            }
            AdapterChoice::Software => {
                instance
                    .request_adapter(&wgpu::RequestAdapterOptions {
                        force_fallback_adapter: true,
                        ..Default::default()
                    })
                    .await
            }
        }
        .map_err(|e| RenderError::NoAdapter {
            reason: e.to_string(),
        })?;
        let adapter_info = adapter.get_info();
        let (device, queue) = open_device(&adapter, "dragteach off-screen").await?;
        let sample_count = best_sample_count(&adapter, format);
        let renderer = Renderer::new(&device, format, sample_count);
        Ok(Self {
            device,
            queue,
            adapter_info,
            renderer,
            last_submit_s: 0.0,
        })
    }

    /// The adapter in use (name, backend, driver).
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.adapter_info
    }

    /// CPU time of the last frame's [`Renderer::render`]: building the draw list,
    /// uploading buffers, encoding and submitting, without waiting for the GPU. This is
    /// the per-frame CPU cost a browser page pays.
    pub fn last_submit_ms(&self) -> f64 {
        self.last_submit_s * 1e3
    }

    /// The MSAA sample count in use.
    pub fn sample_count(&self) -> u32 {
        self.renderer.sample_count()
    }

    /// Renders `scene` from `camera` into a `width × height` image.
    pub fn render(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<image::RgbaImage, RenderError> {
        let max = self.device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::InvalidSize { width, height, max });
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("dragteach off-screen target"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: self.renderer.format(),
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let start = std::time::Instant::now();
        self.renderer
            .render(&self.device, &self.queue, &view, scene, camera);
        self.last_submit_s = start.elapsed().as_secs_f64();
        let pixels = self.read_back(&texture, width, height);
        if let Some(error) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu {
                message: error.to_string(),
            });
        }
        let mut pixels = pixels?;
        if matches!(
            self.renderer.format(),
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        ) {
            for bgra in pixels.chunks_exact_mut(4) {
                bgra.swap(0, 2);
            }
        }
        image::RgbaImage::from_raw(width, height, pixels).ok_or_else(|| RenderError::Readback {
            reason: "pixel count does not match the image size".to_owned(),
        })
    }

    /// Copies the texture into a buffer with rows padded to 256 bytes, maps it and strips
    /// the padding.
    fn read_back(
        &self,
        texture: &wgpu::Texture,
        width: u32,
        height: u32,
    ) -> Result<Vec<u8>, RenderError> {
        let row_bytes = width * 4;
        let padded_row_bytes = row_bytes.div_ceil(ROW_ALIGNMENT) * ROW_ALIGNMENT;
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("dragteach read-back"),
            size: u64::from(padded_row_bytes) * u64::from(height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("dragteach read-back"),
            });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded_row_bytes),
                    rows_per_image: Some(height),
                },
            },
            texture.size(),
        );
        self.queue.submit([encoder.finish()]);

        let (sender, receiver) = std::sync::mpsc::channel();
        buffer.map_async(wgpu::MapMode::Read, .., move |result| {
            // The receiver outlives the poll below; a failed send only means it is gone.
            let _ = sender.send(result);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback {
                reason: e.to_string(),
            })?;
        receiver
            .recv()
            .map_err(|e| RenderError::Readback {
                reason: e.to_string(),
            })?
            .map_err(|e| RenderError::Readback {
                reason: e.to_string(),
            })?;
        let mapped = buffer
            .get_mapped_range(..)
            .map_err(|e| RenderError::Readback {
                reason: e.to_string(),
            })?;
        let mut pixels = Vec::with_capacity((row_bytes * height) as usize);
        for row in mapped.chunks_exact(padded_row_bytes as usize) {
            pixels.extend_from_slice(&row[..row_bytes as usize]);
        }
        drop(mapped);
        buffer.unmap();
        Ok(pixels)
    }
}

/// Renders one scene into an image with a fresh [`OffscreenRenderer`].
///
/// # Examples
/// ```no_run
/// use dragteach_render::{Camera, Scene, render_to_image};
/// let image = render_to_image(&Scene::default(), &Camera::default(), 320, 256)?;
/// assert_eq!(image.dimensions(), (320, 256));
/// # Ok::<(), dragteach_render::RenderError>(())
/// ```
pub fn render_to_image(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
) -> Result<image::RgbaImage, RenderError> {
    OffscreenRenderer::new()?.render(scene, camera, width, height)
}
