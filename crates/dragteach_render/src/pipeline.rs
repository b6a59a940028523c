//! The render pipelines: lit instanced solids (opaque, translucent, and translucent
//! double-sided for the zones) and unlit lines.

use crate::instance::{Instance, LineVertex};
use crate::mesh::MeshVertex;
use crate::renderer::DEPTH_FORMAT;

/// Makes the pipelines, which differ only in shader, blending, culling and depth writes.
pub(crate) struct PipelineFactory<'a> {
    pub device: &'a wgpu::Device,
    pub layout: &'a wgpu::PipelineLayout,
    pub format: wgpu::TextureFormat,
    pub sample_count: u32,
}

impl PipelineFactory<'_> {
    fn pipeline(
        &self,
        label: &str,
        module: &wgpu::ShaderModule,
        buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
        topology: wgpu::PrimitiveTopology,
        translucent: bool,
        double_sided: bool,
    ) -> wgpu::RenderPipeline {
        let blend = if translucent {
            wgpu::BlendState::ALPHA_BLENDING
        } else {
            wgpu::BlendState::REPLACE
        };
        let cull_mode = (topology == wgpu::PrimitiveTopology::TriangleList && !double_sided)
            .then_some(wgpu::Face::Back);
        self.device
            .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(self.layout),
                vertex: wgpu::VertexState {
                    module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    cull_mode,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(!translucent),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: self.sample_count,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: self.format,
                        blend: Some(blend),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
    }

    /// Lit solids; translucent ones are alpha-blended without depth writes.
    pub fn solid(&self, module: &wgpu::ShaderModule, translucent: bool) -> wgpu::RenderPipeline {
        self.solid_with(module, translucent, false)
    }

    /// Translucent solids seen from inside as well as out (zones: the camera may be inside a
    /// keep-in box).
    pub fn double_sided_translucent(&self, module: &wgpu::ShaderModule) -> wgpu::RenderPipeline {
        self.solid_with(module, true, true)
    }

    fn solid_with(
        &self,
        module: &wgpu::ShaderModule,
        translucent: bool,
        double_sided: bool,
    ) -> wgpu::RenderPipeline {
        let vertex_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let instance_attributes = wgpu::vertex_attr_array![
            2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
            6 => Float32x4, 7 => Float32x4, 8 => Float32x4, 9 => Float32x4
        ];
        let buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<MeshVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &vertex_attributes,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Instance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &instance_attributes,
            }),
        ];
        let label = match (translucent, double_sided) {
            (_, true) => "dragteach zones",
            (true, false) => "dragteach translucent solids",
            (false, false) => "dragteach solids",
        };
        self.pipeline(
            label,
            module,
            &buffers,
            wgpu::PrimitiveTopology::TriangleList,
            translucent,
            double_sided,
        )
    }

    pub fn lines(&self, module: &wgpu::ShaderModule) -> wgpu::RenderPipeline {
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4];
        let buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<LineVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attributes,
        })];
        self.pipeline(
            "dragteach lines",
            module,
            &buffers,
            wgpu::PrimitiveTopology::LineList,
            false,
            false,
        )
    }
}
