//! The renderer: pipelines, meshes and buffers, and the draw of a [`Scene`] into any
//! texture view.

use std::sync::{Arc, Weak};

use wgpu::util::DeviceExt;

use crate::camera::Camera;
use crate::draw_list::DrawList;
use crate::instance::{Instance, LineVertex};
use crate::mesh::{MeshVertex, SHAPE_COUNT, Shape};
use crate::mesh_file::TriangleMesh;
use crate::palette;
use crate::pipeline::PipelineFactory;
use crate::scene::Scene;
use crate::shaders;

/// The depth buffer format.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The uniform block both shaders read (`Globals` in the WGSL).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Globals {
    clip_from_world: [[f32; 4]; 4],
    eye_m: [f32; 4],
    key_light: [f32; 4],
    output: [f32; 4],
}

/// A mesh on the GPU.
#[derive(Debug)]
struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    index_format: wgpu::IndexFormat,
}

impl GpuMesh {
    fn new(
        device: &wgpu::Device,
        vertices: &[MeshVertex],
        indices: &[u8],
        index_count: usize,
        index_format: wgpu::IndexFormat,
    ) -> Self {
        Self {
            vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("dragteach mesh vertices"),
                contents: bytemuck::cast_slice(vertices),
                usage: wgpu::BufferUsages::VERTEX,
            }),
            indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("dragteach mesh indices"),
                contents: indices,
                usage: wgpu::BufferUsages::INDEX,
            }),
            index_count: index_count as u32,
            index_format,
        }
    }

    /// Draws `batch` of the bound instance buffer with this mesh.
    fn draw(&self, pass: &mut wgpu::RenderPass<'_>, instances: &wgpu::Buffer, batch: Batch) {
        if batch.count == 0 {
            return;
        }
        let stride = std::mem::size_of::<Instance>() as u64;
        // Offsetting the buffer, not `first_instance`, keeps WebGL2 (no base instance) on
        // the same path.
        let start = u64::from(batch.first) * stride;
        let end = start + u64::from(batch.count) * stride;
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_vertex_buffer(1, instances.slice(start..end));
        pass.set_index_buffer(self.indices.slice(..), self.index_format);
        pass.draw_indexed(0..self.index_count, 0, 0..batch.count);
    }
}

/// A description's mesh uploaded, kept while some scene still holds the mesh.
#[derive(Debug)]
struct UploadedMesh {
    mesh: Weak<TriangleMesh>,
    gpu: GpuMesh,
}

/// The index in `uploaded` of `mesh`, uploading it the first time it is drawn.
fn uploaded_index(
    uploaded: &mut Vec<UploadedMesh>,
    device: &wgpu::Device,
    mesh: &Arc<TriangleMesh>,
) -> usize {
    let here = Arc::downgrade(mesh);
    if let Some(k) = uploaded.iter().position(|u| Weak::ptr_eq(&u.mesh, &here)) {
        return k;
    }
    uploaded.push(UploadedMesh {
        mesh: here,
        gpu: GpuMesh::new(
            device,
            &mesh.vertices,
            bytemuck::cast_slice(&mesh.indices),
            mesh.indices.len(),
            wgpu::IndexFormat::Uint32,
        ),
    });
    uploaded.len() - 1
}

/// A vertex buffer that grows (to the next power of two) when a frame needs more.
#[derive(Debug)]
struct GrowingBuffer {
    label: &'static str,
    buffer: wgpu::Buffer,
}

impl GrowingBuffer {
    fn new(device: &wgpu::Device, label: &'static str, size: u64) -> Self {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self { label, buffer }
    }

    fn upload(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, data: &[u8]) {
        let needed = data.len() as u64;
        if needed > self.buffer.size() {
            *self = Self::new(device, self.label, needed.next_power_of_two());
        }
        if !data.is_empty() {
            queue.write_buffer(&self.buffer, 0, data);
        }
    }
}

/// Depth (and multisampled colour) textures for one target size.
#[derive(Debug)]
struct FrameTargets {
    size: (u32, u32),
    depth: wgpu::TextureView,
    msaa_colour: Option<wgpu::TextureView>,
}

/// A run of instances of one shape in the instance buffer.
#[derive(Debug, Clone, Copy, Default)]
struct Batch {
    first: u32,
    count: u32,
}

/// Draws [`Scene`]s. Owns its pipelines and GPU buffers; create one per device and target
/// format, then call [`Renderer::render`] every frame.
///
/// Linear targets (`Bgra8Unorm`, `Rgba8Unorm`) give exactly the golden images: the shaders
/// encode sRGB themselves. sRGB targets look the same but resolve MSAA in linear light, so
/// silhouette edges differ slightly; prefer a linear canvas format where there is a choice.
///
/// # Examples
/// Drawing a frame into a window's or canvas's surface texture:
/// ```no_run
/// use dragteach_render::{Camera, Renderer, Scene, best_sample_count, wgpu};
///
/// fn frame(
///     adapter: &wgpu::Adapter,
///     device: &wgpu::Device,
///     queue: &wgpu::Queue,
///     surface_view: &wgpu::TextureView,
/// ) {
///     let format = wgpu::TextureFormat::Bgra8Unorm;
///     // Made once, kept between frames.
///     let mut renderer = Renderer::new(device, format, best_sample_count(adapter, format));
///     renderer.render(device, queue, surface_view, &Scene::default(), &Camera::default());
/// }
/// ```
#[derive(Debug)]
pub struct Renderer {
    format: wgpu::TextureFormat,
    sample_count: u32,
    globals: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    solid_opaque: wgpu::RenderPipeline,
    solid_translucent: wgpu::RenderPipeline,
    zones: wgpu::RenderPipeline,
    lines: wgpu::RenderPipeline,
    meshes: Vec<GpuMesh>,
    uploaded: Vec<UploadedMesh>,
    /// This frame's mesh batches (index into `uploaded`), opaque then translucent.
    mesh_batches: Vec<(usize, Batch, bool)>,
    instances: GrowingBuffer,
    line_vertices: GrowingBuffer,
    targets: Option<FrameTargets>,
    draw_list: DrawList,
    staging: Vec<Instance>,
}

/// The MSAA sample count to use with this adapter and colour format: 4 where both the
/// colour format and the depth format support it, else 1.
pub fn best_sample_count(adapter: &wgpu::Adapter, format: wgpu::TextureFormat) -> u32 {
    let colour = adapter.get_texture_format_features(format).flags;
    let depth = adapter.get_texture_format_features(DEPTH_FORMAT).flags;
    if colour.sample_count_supported(4) && depth.sample_count_supported(4) {
        4
    } else {
        1
    }
}

impl Renderer {
    /// Builds the pipelines for targets of `format`, multisampled `sample_count` times
    /// (1 or 4; see [`best_sample_count`]; any other value is taken as 1).
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat, sample_count: u32) -> Self {
        let sample_count = if sample_count == 4 { 4 } else { 1 };
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("dragteach globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("dragteach globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("dragteach globals"),
            layout: &bind_group_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("dragteach"),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        let mesh_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("mesh.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shaders::MESH_WGSL.into()),
        });
        let line_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("line.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shaders::LINE_WGSL.into()),
        });
        let pipes = PipelineFactory {
            device,
            layout: &layout,
            format,
            sample_count,
        };
        let meshes = Shape::ALL
            .iter()
            .map(|shape| {
                let data = shape.mesh();
                GpuMesh::new(
                    device,
                    &data.vertices,
                    bytemuck::cast_slice(&data.indices),
                    data.indices.len(),
                    wgpu::IndexFormat::Uint16,
                )
            })
            .collect();
        Self {
            format,
            sample_count,
            globals,
            bind_group,
            solid_opaque: pipes.solid(&mesh_module, false),
            solid_translucent: pipes.solid(&mesh_module, true),
            zones: pipes.double_sided_translucent(&mesh_module),
            lines: pipes.lines(&line_module),
            meshes,
            uploaded: Vec::new(),
            mesh_batches: Vec::new(),
            instances: GrowingBuffer::new(device, "dragteach instances", 64 * 1024),
            line_vertices: GrowingBuffer::new(device, "dragteach lines", 16 * 1024),
            targets: None,
            draw_list: DrawList::default(),
            staging: Vec::new(),
        }
    }

    /// The colour format this renderer draws into.
    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// The MSAA sample count in use (1 or 4).
    pub fn sample_count(&self) -> u32 {
        self.sample_count
    }

    /// Draws `scene` seen by `camera` into `target`, a view of a single-sampled 2D texture
    /// of this renderer's format (a window's surface texture, or an off-screen texture),
    /// clearing it first, and submits the work to `queue`.
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        target: &wgpu::TextureView,
        scene: &Scene,
        camera: &Camera,
    ) {
        let size = target.texture().size();
        let (width, height) = (size.width.max(1), size.height.max(1));
        self.prepare(device, queue, scene, camera, (width, height));
        let (batches, zones) = self.upload_instances(device, queue);
        let Some(targets) = &self.targets else {
            return;
        };

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("dragteach frame"),
        });
        {
            let (view, resolve_target, store) = match &targets.msaa_colour {
                Some(msaa) => (msaa, Some(target), wgpu::StoreOp::Discard),
                None => (target, None, wgpu::StoreOp::Store),
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("dragteach scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(self.clear_colour(scene)),
                        store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &targets.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);

            pass.set_pipeline(&self.solid_opaque);
            self.draw_batches(&mut pass, &batches[..SHAPE_COUNT]);
            self.draw_mesh_batches(&mut pass, false);

            let line_count = self.draw_list.lines.len() as u32;
            if line_count > 0 {
                pass.set_pipeline(&self.lines);
                pass.set_vertex_buffer(0, self.line_vertices.buffer.slice(..));
                pass.draw(0..line_count, 0..1);
            }

            pass.set_pipeline(&self.solid_translucent);
            self.draw_batches(&mut pass, &batches[SHAPE_COUNT..]);
            self.draw_mesh_batches(&mut pass, true);

            // Zones last, over everything, seen from both sides.
            if zones.count > 0 {
                pass.set_pipeline(&self.zones);
                let mut only_cubes = [Batch::default(); SHAPE_COUNT];
                only_cubes[Shape::Cube.index()] = zones;
                self.draw_batches(&mut pass, &only_cubes);
            }
        }
        queue.submit([encoder.finish()]);
    }

    fn draw_batches(&self, pass: &mut wgpu::RenderPass<'_>, batches: &[Batch]) {
        for (mesh, batch) in self.meshes.iter().zip(batches) {
            mesh.draw(pass, &self.instances.buffer, *batch);
        }
    }

    fn draw_mesh_batches(&self, pass: &mut wgpu::RenderPass<'_>, translucent: bool) {
        for &(k, batch, t) in &self.mesh_batches {
            if t == translucent {
                self.uploaded[k]
                    .gpu
                    .draw(pass, &self.instances.buffer, batch);
            }
        }
    }

    fn clear_colour(&self, scene: &Scene) -> wgpu::Color {
        let [r, g, b, a] = scene.background;
        let channel = |c: f32| {
            // The clear value is stored as given: linear targets get the display value,
            // sRGB targets the linear value they will encode back.
            f64::from(if self.format.is_srgb() {
                palette::srgb_to_linear(c)
            } else {
                c
            })
        };
        wgpu::Color {
            r: channel(r),
            g: channel(g),
            b: channel(b),
            a: f64::from(a),
        }
    }

    /// Builds the draw list, writes the globals and makes the size-dependent targets.
    fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        camera: &Camera,
        (width, height): (u32, u32),
    ) {
        self.draw_list.build(scene);
        let clip_from_world = camera.clip_from_world(width as f32, height as f32);
        let eye = camera.eye_m();
        // The key light follows the camera: above, behind and to the left of the viewer,
        // so the arm reads the same from every side.
        let forward = (camera.target_m - eye).normalize_or_zero();
        let right = forward.cross(glam::Vec3::Z).normalize_or(glam::Vec3::X);
        let key = (-0.55 * forward + 0.75 * glam::Vec3::Z - 0.35 * right).normalize_or_zero();
        let globals = Globals {
            clip_from_world: clip_from_world.to_cols_array_2d(),
            eye_m: eye.extend(1.0).to_array(),
            key_light: key.extend(0.0).to_array(),
            output: [if self.format.is_srgb() { 0.0 } else { 1.0 }, 0.0, 0.0, 0.0],
        };
        queue.write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
        if self.targets.as_ref().map(|t| t.size) != Some((width, height)) {
            self.targets = Some(self.make_targets(device, (width, height)));
        }
    }

    fn make_targets(&self, device: &wgpu::Device, (width, height): (u32, u32)) -> FrameTargets {
        let texture = |label, format| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d {
                        width,
                        height,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: self.sample_count,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
                .create_view(&wgpu::TextureViewDescriptor::default())
        };
        FrameTargets {
            size: (width, height),
            depth: texture("dragteach depth", DEPTH_FORMAT),
            msaa_colour: (self.sample_count > 1).then(|| texture("dragteach msaa", self.format)),
        }
    }

    /// Packs the draw list into the instance and line buffers; returns the batches, opaque
    /// shapes first, then translucent, and the zones' cubes.
    fn upload_instances(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> ([Batch; 2 * SHAPE_COUNT], Batch) {
        let mut batches = [Batch::default(); 2 * SHAPE_COUNT];
        self.staging.clear();
        let groups = self
            .draw_list
            .opaque
            .iter()
            .chain(self.draw_list.translucent.iter());
        for (batch, list) in batches.iter_mut().zip(groups) {
            batch.first = self.staging.len() as u32;
            batch.count = list.len() as u32;
            self.staging.extend_from_slice(list);
        }
        let zones = Batch {
            first: self.staging.len() as u32,
            count: self.draw_list.zones.len() as u32,
        };
        self.staging.extend_from_slice(&self.draw_list.zones);
        // Meshes no scene holds any more are let go.
        self.uploaded.retain(|u| u.mesh.strong_count() > 0);
        self.mesh_batches.clear();
        let lists = [
            (false, &self.draw_list.opaque_meshes),
            (true, &self.draw_list.translucent_meshes),
        ];
        for (translucent, list) in lists {
            for entry in list.iter().filter(|e| !e.instances.is_empty()) {
                let batch = Batch {
                    first: self.staging.len() as u32,
                    count: entry.instances.len() as u32,
                };
                self.staging.extend_from_slice(&entry.instances);
                let k = uploaded_index(&mut self.uploaded, device, &entry.mesh);
                self.mesh_batches.push((k, batch, translucent));
            }
        }
        self.instances
            .upload(device, queue, bytemuck::cast_slice(&self.staging));
        self.line_vertices.upload(
            device,
            queue,
            bytemuck::cast_slice::<LineVertex, u8>(&self.draw_list.lines),
        );
        (batches, zones)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Rust uniform block has the size naga lays the WGSL `Globals` out with, in both
    /// shaders.
    #[test]
    fn globals_match_the_wgsl_layout() {
        for source in [shaders::MESH_WGSL, shaders::LINE_WGSL] {
            let module = naga::front::wgsl::parse_str(source).expect("valid WGSL");
            let mut layouter = naga::proc::Layouter::default();
            layouter.update(module.to_ctx()).expect("layout");
            let (globals, _) = module
                .types
                .iter()
                .find(|(_, ty)| ty.name.as_deref() == Some("Globals"))
                .expect("a Globals struct");
            assert_eq!(
                layouter[globals].size as usize,
                std::mem::size_of::<Globals>()
            );
        }
    }

    #[test]
    fn vertex_strides_are_what_the_layouts_say() {
        assert_eq!(std::mem::size_of::<Instance>(), 8 * 16);
        assert_eq!(std::mem::size_of::<LineVertex>(), 28);
        assert_eq!(std::mem::size_of::<crate::mesh::MeshVertex>(), 24);
    }
}
