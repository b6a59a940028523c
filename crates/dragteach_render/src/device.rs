//! The one device set-up of every path that draws: the off-screen images and a window's or
//! a canvas's surface open their device here, with WebGL2 downlevel limits (what the browser
//! gets), so nothing relies on more than the web can do.

use crate::error::RenderError;

/// Opens a device and its queue on `adapter`, asking for no features and WebGL2 downlevel
/// limits (raised to the adapter's texture sizes).
pub async fn open_device(
    adapter: &wgpu::Adapter,
    label: &str,
) -> Result<(wgpu::Device, wgpu::Queue), RenderError> {
    adapter
        .request_device(&wgpu::DeviceDescriptor {
            label: Some(label),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_webgl2_defaults()
                .using_resolution(adapter.limits()),
            ..Default::default()
        })
        .await
        .map_err(|source| RenderError::RequestDevice {
            adapter: adapter.get_info().name,
            source,
        })
}

/// True for a software rasterizer (SwiftShader, llvmpipe, lavapipe, or any CPU adapter).
pub fn is_software(info: &wgpu::AdapterInfo) -> bool {
    info.device_type == wgpu::DeviceType::Cpu
        || ["SwiftShader", "llvmpipe"]
            .iter()
            .any(|name| info.name.contains(name))
}
