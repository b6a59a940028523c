//! Drawing into a surface: the web page's canvas (or a window), beside the off-screen path
//! and sharing its device set-up ([`crate::device`]).

use crate::camera::Camera;
use crate::device::{is_software, open_device};
use crate::error::RenderError;
use crate::renderer::{Renderer, best_sample_count};
use crate::scene::Scene;

/// A surface with its device, queue and renderer.
#[derive(Debug)]
pub struct SurfaceRenderer {
    surface: wgpu::Surface<'static>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    renderer: Renderer,
    description: String,
}

impl SurfaceRenderer {
    /// Opens `target` (a canvas, a window) of `width × height` pixels on `instance`: the
    /// adapter that can present to it, a device with WebGL2 downlevel limits, an sRGB format
    /// where the surface has one, 4× MSAA where supported, except on a software rasterizer,
    /// which would spend most of a frame on it (single-sampled there, so the view keeps its
    /// frame rate).
    pub async fn new(
        instance: &wgpu::Instance,
        target: impl Into<wgpu::SurfaceTarget<'static>>,
        width: u32,
        height: u32,
    ) -> Result<Self, RenderError> {
        let surface = instance
            .create_surface(target)
            .map_err(|e| RenderError::Surface {
                reason: e.to_string(),
            })?;
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::default(),
                force_fallback_adapter: false,
                compatible_surface: Some(&surface),
                ..Default::default()
            })
            .await
            .map_err(|e| RenderError::NoAdapter {
                reason: e.to_string(),
            })?;
        let info = adapter.get_info();
        let (device, queue) = open_device(&adapter, "dragteach surface").await?;
        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(wgpu::TextureFormat::is_srgb)
            .or_else(|| caps.formats.first().copied())
            .ok_or(RenderError::NoSurfaceFormat)?;
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            width: width.max(1),
            height: height.max(1),
            present_mode: wgpu::PresentMode::Fifo,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps
                .alpha_modes
                .first()
                .copied()
                .unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
            color_space: Default::default(),
        };
        surface.configure(&device, &config);
        let sample_count = if is_software(&info) {
            1
        } else {
            best_sample_count(&adapter, format)
        };
        let renderer = Renderer::new(&device, format, sample_count);
        let backend = match info.backend {
            wgpu::Backend::BrowserWebGpu => "WebGPU",
            wgpu::Backend::Gl => "WebGL2",
            wgpu::Backend::Vulkan => "Vulkan",
            wgpu::Backend::Metal => "Metal",
            wgpu::Backend::Dx12 => "DirectX 12",
            _ => "other",
        };
        Ok(Self {
            surface,
            device,
            queue,
            config,
            renderer,
            description: format!("{backend} ({}), {sample_count}× MSAA", info.name),
        })
    }

    /// The graphics backend, the adapter's name and the MSAA in use, e.g.
    /// `WebGPU (…), 4× MSAA`.
    pub fn description(&self) -> &str {
        &self.description
    }

    /// Draws `scene` from `camera` into the surface at `width × height` pixels (its size
    /// follows the canvas's backing size) and presents it. A surface that is outdated or lost
    /// is configured again and the frame skipped.
    pub fn draw(&mut self, scene: &Scene, camera: &Camera, width: u32, height: u32) {
        let (w, h) = (width.max(1), height.max(1));
        if (w, h) != (self.config.width, self.config.height) {
            self.config.width = w;
            self.config.height = h;
            self.surface.configure(&self.device, &self.config);
        }
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(&self.device, &self.config);
                return;
            }
            _ => return,
        };
        let target = frame
            .texture
            .create_view(&wgpu::TextureViewDescriptor::default());
        self.renderer
            .render(&self.device, &self.queue, &target, scene, camera);
        self.queue.present(frame);
    }
}
