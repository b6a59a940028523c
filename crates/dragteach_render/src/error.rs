//! The error type of the renderer.

/// What can go wrong while setting up the GPU or drawing a scene.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// No adapter matched the request: no GPU and no software driver (such as lavapipe) found.
    #[error(
        "no graphics adapter found ({reason}); on Debian install the CPU Vulkan driver with \
         `apt-get install -y mesa-vulkan-drivers libvulkan1`"
    )]
    NoAdapter {
        /// What wgpu reported.
        reason: String,
    },
    /// The adapter refused to create a device with the limits the renderer needs.
    #[error("the adapter {adapter:?} refused a device: {source}")]
    RequestDevice {
        /// The adapter's name.
        adapter: String,
        /// What wgpu reported.
        #[source]
        source: wgpu::RequestDeviceError,
    },
    /// No surface could be made on the target (a browser without WebGPU or WebGL2).
    #[error("no surface could be made on the target: {reason}")]
    Surface {
        /// What wgpu reported.
        reason: String,
    },
    /// The surface offers no colour format.
    #[error("the surface offers no colour format")]
    NoSurfaceFormat,
    /// The image size is zero or beyond the device's texture limit.
    #[error("image size {width}x{height} is not between 1 and {max} in both directions")]
    InvalidSize {
        /// Requested width in pixels.
        width: u32,
        /// Requested height in pixels.
        height: u32,
        /// The device's largest texture side.
        max: u32,
    },
    /// The off-screen renderer does not draw into this texture format.
    #[error("off-screen images cannot be rendered in {format:?}")]
    UnsupportedFormat {
        /// The format asked for.
        format: wgpu::TextureFormat,
    },
    /// wgpu reported a validation or out-of-memory error while drawing.
    #[error("the GPU rejected the frame: {message}")]
    Gpu {
        /// wgpu's message.
        message: String,
    },
    /// Reading the rendered image back from the GPU failed.
    #[error("reading the image back failed: {reason}")]
    Readback {
        /// What failed.
        reason: String,
    },
}
