//! The wgpu device, pipeline, offscreen targets and readback.

use std::collections::HashMap;

use lanekeep_track::Track;
use wgpu::util::DeviceExt;

use crate::camera::{CameraConfig, CameraPose, Mat4};
use crate::config::{SceneConfig, World, sun_direction};
use crate::error::{RenderError, Result};
use crate::frustum::Frustum;
use crate::mesh::{SKY, Vertex};
use crate::order::{REVERSED_CLEAR_DEPTH, reverse_triangles, reversed_range};
use crate::preprocess::{Image, box_downsample};
use crate::scene::Scene;
use crate::world::build_scene_seen_from;

/// Which graphics API to render with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// Vulkan if it has an adapter (a GPU, else Mesa's lavapipe), otherwise GL (a GPU, else
    /// llvmpipe). The two are never opened together: with both backends in one process,
    /// Mesa's software drivers corrupted the heap in about 1 run in 50 (glibc aborted with
    /// "double free or corruption"; 0 in 150 runs with either alone).
    #[default]
    Auto,
    /// Vulkan only.
    Vulkan,
    /// OpenGL (EGL) only.
    Gl,
}

impl Backend {
    fn flags(self) -> wgpu::Backends {
        match self {
            Backend::Auto | Backend::Vulkan => wgpu::Backends::VULKAN,
            Backend::Gl => wgpu::Backends::GL,
        }
    }

    /// Parses `auto`, `vulkan` or `gl`.
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Some(Self::Auto),
            "vulkan" | "vk" => Some(Self::Vulkan),
            "gl" | "gles" | "opengl" => Some(Self::Gl),
            _ => None,
        }
    }
}

/// Which scene chunks a render draws, and in which order. Both give the same pixels, bit
/// for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Drawing {
    /// Every chunk ahead of the camera within its far distance (a half-disc, about three
    /// times the horizontal field of view), in build order with the depth test `Less`.
    /// The renderer as it was, kept to test and measure the default against.
    AllAhead,
    /// Of those, only the runs of triangles that reach into the view volume (see
    /// [`crate::scene::Group`]): a triangle wholly outside it would be clipped away, so
    /// the rasterizer need not transform, clip and bin it. Drawn last triangle first, so
    /// that the depth test rejects the ground beneath the road before it is shaded (see
    /// [`crate::order`]).
    #[default]
    Culled,
}

/// Which fragment shader colours the scene (`shaders/scene.wgsl`). Both give the same
/// pixels, bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Shading {
    /// Two noise lookups for every pixel, weighted by its material. Software rasterizers
    /// shade pixels in groups and run every branch any of them takes, so every pixel
    /// paid for [`Shading::Reference`]'s three: this draws about 1.06x the model inputs
    /// a second on lavapipe, 1.08x the full frames (`lanekeep bench render --shading`).
    #[default]
    Uniform,
    /// The shader as it was: a branch per material (grass two lookups, asphalt one,
    /// the rest none). Kept to test and measure the default against; its pipelines are
    /// built the first time it is asked for.
    Reference,
}

impl Shading {
    /// The shader's vertex and fragment entry points.
    fn entry_points(self) -> (&'static str, &'static str) {
        match self {
            Shading::Uniform => ("vs_main", "fs_main"),
            Shading::Reference => ("vs_reference", "fs_reference"),
        }
    }
}

/// One shading's pipelines: the depth test `Less` for the build order
/// ([`Drawing::AllAhead`]) and `LessEqual` for the reversed order ([`Drawing::Culled`]).
struct Pipelines {
    in_order: wgpu::RenderPipeline,
    reversed: wgpu::RenderPipeline,
    /// The fragment entry point both were built with.
    fragment: &'static str,
}

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Uniform slots are this far apart (the minimum dynamic-offset alignment everywhere).
const UNIFORM_STRIDE: u64 = 256;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Uniforms {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    sun: [f32; 4],
    sky: [f32; 4],
    params: [f32; 4],
}

struct Target {
    width: u32,
    height: u32,
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
}

/// An offscreen renderer for one track's scene.
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    shader: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    /// [`Shading::Uniform`]'s pipelines.
    pipelines: Pipelines,
    /// [`Shading::Reference`]'s, once asked for.
    reference_pipelines: Option<Pipelines>,
    bind_layout: wgpu::BindGroupLayout,
    uniforms: wgpu::Buffer,
    uniform_slots: u64,
    bind_group: wgpu::BindGroup,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    /// The triangles of `indices` in reverse order ([`crate::order::reverse_triangles`]).
    indices_reversed: wgpu::Buffer,
    /// Length of either index list.
    index_count: u32,
    scene_chunks: Scene,
    targets: HashMap<(u32, u32), Target>,
    camera: CameraConfig,
    scene: SceneConfig,
    adapter: String,
    track_source: std::path::PathBuf,
    drawing: Drawing,
    /// Which pipelines draw ([`Renderer::set_shading`]).
    shading: Shading,
    drawn_triangles: usize,
    /// The fragment entry point the last render ran.
    last_fragment: Option<&'static str>,
}

/// A track's scene on the device.
struct Uploaded {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    indices_reversed: wgpu::Buffer,
    index_count: u32,
    scene: Scene,
}

fn upload_scene(
    device: &wgpu::Device,
    track: &Track,
    cfg: &SceneConfig,
    camera: &CameraConfig,
) -> Uploaded {
    let mut scene = build_scene_seen_from(track, cfg, camera.far_m, camera.height_m);
    let mesh = std::mem::take(&mut scene.mesh);
    let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("vertices"),
        contents: bytemuck::cast_slice(&mesh.vertices),
        usage: wgpu::BufferUsages::VERTEX,
    });
    let index_buffer = |label, indices: &[u32]| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(indices),
            usage: wgpu::BufferUsages::INDEX,
        })
    };
    Uploaded {
        vertices,
        indices: index_buffer("indices", &mesh.indices),
        indices_reversed: index_buffer("indices reversed", &reverse_triangles(&mesh.indices)),
        index_count: mesh.indices.len() as u32,
        scene,
    }
}

const INSTALL_HINT: &str = "no graphics adapter found. On a machine without a GPU install Mesa's software \
     rasterizers: `apt-get install mesa-vulkan-drivers libvulkan1` (Vulkan lavapipe) or \
     `apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri` (GL llvmpipe)";

/// Opens an instance for `backend` and picks its best adapter: for [`Backend::Auto`] Vulkan
/// first and GL only when Vulkan has no adapter at all.
fn open_adapter(backend: Backend) -> Result<(wgpu::Instance, wgpu::Adapter)> {
    let open = |flags: wgpu::Backends| {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = flags;
        let instance = wgpu::Instance::new(desc);
        let adapter = pick_adapter(&instance, flags);
        (instance, adapter)
    };
    let (instance, adapter) = open(backend.flags());
    match (adapter, backend) {
        (Some(a), _) => Ok((instance, a)),
        (None, Backend::Auto) => {
            drop(instance);
            match open(wgpu::Backends::GL) {
                (i, Some(a)) => Ok((i, a)),
                (_, None) => Err(no_adapter(backend)),
            }
        }
        (None, _) => Err(no_adapter(backend)),
    }
}

fn no_adapter(backend: Backend) -> RenderError {
    RenderError::NoAdapter {
        backend: format!("{backend:?}").to_lowercase(),
        detail: INSTALL_HINT.to_string(),
    }
}

/// Ranks one backend's adapters: discrete GPUs, integrated GPUs, others, then software
/// rasterizers.
fn pick_adapter(instance: &wgpu::Instance, flags: wgpu::Backends) -> Option<wgpu::Adapter> {
    let adapters = pollster::block_on(instance.enumerate_adapters(flags));
    let rank = |a: &wgpu::Adapter| {
        let info = a.get_info();
        let software = info.device_type == wgpu::DeviceType::Cpu
            || info.name.to_ascii_lowercase().contains("llvmpipe")
            || info.name.to_ascii_lowercase().contains("softpipe");
        match info.device_type {
            _ if software => 3,
            wgpu::DeviceType::DiscreteGpu => 0,
            wgpu::DeviceType::IntegratedGpu => 1,
            _ => 2,
        }
    };
    adapters.into_iter().min_by_key(rank)
}

/// The adapter as one line: its name, backend, driver and the driver's version (Mesa's
/// release for llvmpipe and lavapipe, which decides their pixels as much as LLVM's does),
/// e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, llvmpipe, Mesa 22.3.6 (LLVM 15.0.6))`.
fn adapter_name(info: &wgpu::AdapterInfo) -> String {
    let backend = format!("{:?}", info.backend);
    let parts: Vec<&str> = [backend.as_str(), &info.driver, &info.driver_info]
        .into_iter()
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .collect();
    format!("{} ({})", info.name, parts.join(", "))
}

/// Which faces the scene's pipelines skip: the varied world's are all wound
/// counter-clockwise seen from outside (from above for the flat ones, from outside for
/// the objects' sides), so its back faces, always hidden behind front ones, need not be
/// rasterized; the clean world draws every face, as it always did, so that its pixels stay
/// what they were bit for bit.
fn cull_mode(scene: &SceneConfig) -> Option<wgpu::Face> {
    match scene.kind {
        World::Varied => Some(wgpu::Face::Back),
        World::Clean => None,
    }
}

/// `shading`'s two pipelines (see [`Pipelines`]).
fn make_pipelines(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    shader: &wgpu::ShaderModule,
    shading: Shading,
    cull: Option<wgpu::Face>,
) -> Pipelines {
    let attributes =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3, 3 => Float32];
    let (vs, fs) = shading.entry_points();
    let pipeline = |depth_compare| {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("scene"),
            layout: Some(layout),
            vertex: wgpu::VertexState {
                module: shader,
                entry_point: Some(vs),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attributes,
                })],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                front_face: wgpu::FrontFace::Ccw,
                cull_mode: cull,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(depth_compare),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: shader,
                entry_point: Some(fs),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: COLOR_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
    };
    Pipelines {
        in_order: pipeline(wgpu::CompareFunction::Less),
        reversed: pipeline(wgpu::CompareFunction::LessEqual),
        fragment: fs,
    }
}

impl Renderer {
    /// Creates a device on `backend` and uploads the scene of `track`.
    pub fn new(
        track: &Track,
        camera: &CameraConfig,
        scene: &SceneConfig,
        backend: Backend,
    ) -> Result<Self> {
        camera.validate()?;
        scene.validate()?;
        let (_instance, adapter) = open_adapter(backend)?;
        let info = adapter.get_info();
        let adapter_name = adapter_name(&info);
        tracing::info!(adapter = %adapter_name, "render adapter");
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("lanekeep"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../../shaders/scene.wgsl").into()),
        });
        let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("camera"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<Uniforms>() as u64),
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        let pipelines = make_pipelines(
            &device,
            &layout,
            &shader,
            Shading::Uniform,
            cull_mode(scene),
        );

        let up = upload_scene(&device, track, scene, camera);
        let (uniforms, bind_group) = Self::make_uniforms(&device, &bind_layout, 1);
        Ok(Self {
            device,
            queue,
            shader,
            pipeline_layout: layout,
            pipelines,
            reference_pipelines: None,
            bind_layout,
            uniforms,
            uniform_slots: 1,
            bind_group,
            vertices: up.vertices,
            indices: up.indices,
            indices_reversed: up.indices_reversed,
            index_count: up.index_count,
            scene_chunks: up.scene,
            track_source: track.source().to_path_buf(),
            targets: HashMap::new(),
            camera: *camera,
            scene: *scene,
            adapter: adapter_name,
            drawing: Drawing::default(),
            shading: Shading::default(),
            last_fragment: None,
            drawn_triangles: 0,
        })
    }

    /// Replaces the scene with `track`'s, keeping the device, pipelines and render
    /// targets (much cheaper than a new renderer when one worker drives several tracks).
    pub fn load_track(&mut self, track: &Track) {
        let up = upload_scene(&self.device, track, &self.scene, &self.camera);
        self.vertices = up.vertices;
        self.indices = up.indices;
        self.indices_reversed = up.indices_reversed;
        self.index_count = up.index_count;
        self.scene_chunks = up.scene;
        self.track_source = track.source().to_path_buf();
    }

    /// The file of the track whose scene is loaded.
    pub fn track_source(&self) -> &std::path::Path {
        &self.track_source
    }

    fn make_uniforms(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        slots: u64,
    ) -> (wgpu::Buffer, wgpu::BindGroup) {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("camera uniforms"),
            size: slots * UNIFORM_STRIDE,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("camera"),
            layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(std::mem::size_of::<Uniforms>() as u64),
                }),
            }],
        });
        (buffer, group)
    }

    /// The adapter in use, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, llvmpipe, Mesa
    /// 22.3.6 (LLVM 15.0.6))`.
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Triangles in the scene.
    pub fn triangles(&self) -> usize {
        self.index_count as usize / 3
    }

    /// What later renders draw (the images are the same either way).
    pub fn set_drawing(&mut self, drawing: Drawing) {
        self.drawing = drawing;
    }

    /// How later renders shade (the images are the same either way).
    pub fn set_shading(&mut self, shading: Shading) {
        if shading == Shading::Reference && self.reference_pipelines.is_none() {
            self.reference_pipelines = Some(make_pipelines(
                &self.device,
                &self.pipeline_layout,
                &self.shader,
                Shading::Reference,
                cull_mode(&self.scene),
            ));
        }
        self.shading = shading;
    }

    /// Triangles the last render submitted, over all its views.
    pub fn drawn_triangles(&self) -> usize {
        self.drawn_triangles
    }

    /// The fragment shader entry point (in `shaders/scene.wgsl`) that the last render's
    /// pipeline ran: `fs_main` for [`Shading::Uniform`], `fs_reference` for
    /// [`Shading::Reference`]; `None` before the first render.
    pub fn fragment_entry_point(&self) -> Option<&'static str> {
        self.last_fragment
    }

    /// The camera configuration.
    pub fn camera(&self) -> &CameraConfig {
        &self.camera
    }

    fn target(&mut self, width: u32, height: u32) -> &Target {
        let device = &self.device;
        self.targets.entry((width, height)).or_insert_with(|| {
            let size = wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            };
            let color = device.create_texture(&wgpu::TextureDescriptor {
                label: Some("color"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: COLOR_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            });
            let depth = device.create_texture(&wgpu::TextureDescriptor {
                label: Some("depth"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: DEPTH_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                view_formats: &[],
            });
            let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
            let padded_row = (width * 4).div_ceil(align) * align;
            let readback = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: u64::from(padded_row) * u64::from(height),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            Target {
                width,
                height,
                color_view: color.create_view(&Default::default()),
                depth_view: depth.create_view(&Default::default()),
                color,
                readback,
                padded_row,
            }
        })
    }

    fn uniforms_for(&self, view_proj: &Mat4, pose: &CameraPose) -> Uniforms {
        let s = sun_direction(&self.scene);
        Uniforms {
            view_proj: view_proj.to_gpu(),
            eye: [
                pose.eye[0] as f32,
                pose.eye[1] as f32,
                pose.eye[2] as f32,
                1.0,
            ],
            sun: [s[0], s[1], s[2], 0.0],
            sky: [SKY[0], SKY[1], SKY[2], 1.0],
            params: [self.scene.haze_m as f32, 0.55, 0.55, 0.0],
        }
    }

    /// Renders `poses.len()` views with projection `proj`, each `w x h`, stacked as tiles
    /// of one atlas in one submission, and reads them back as RGB images.
    fn render_tiles(
        &mut self,
        poses: &[CameraPose],
        proj: &Mat4,
        w: u32,
        h: u32,
    ) -> Result<Vec<Image>> {
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        let n = poses.len() as u32;
        let max = self.device.limits().max_texture_dimension_2d;
        if h * n > max {
            return Err(RenderError::Invalid {
                field: "tiles".into(),
                reason: format!(
                    "{n} tiles of {w}x{h} exceed the adapter's {max}-pixel texture limit; render \
                     fewer at once"
                ),
            });
        }
        if u64::from(n) > self.uniform_slots {
            let (b, g) = Self::make_uniforms(&self.device, &self.bind_layout, u64::from(n));
            self.uniforms = b;
            self.bind_group = g;
            self.uniform_slots = u64::from(n);
        }
        // Callers pose the camera as if the ground were flat; the scene puts it on its own.
        let grounded: Vec<CameraPose>;
        let poses = if self.scene_chunks.relief.is_some() {
            grounded = poses
                .iter()
                .map(|p| self.scene_chunks.on_ground(p))
                .collect();
            &grounded[..]
        } else {
            poses
        };
        let view_projs: Vec<Mat4> = poses.iter().map(|p| proj.mul(&p.view())).collect();
        let frustums: Vec<Option<Frustum>> = view_projs
            .iter()
            .map(|vp| (self.drawing == Drawing::Culled).then(|| Frustum::of(vp)))
            .collect();
        let mut data = vec![0u8; (UNIFORM_STRIDE * u64::from(n)) as usize];
        for (i, (pose, vp)) in poses.iter().zip(&view_projs).enumerate() {
            let u = self.uniforms_for(vp, pose);
            let off = i * UNIFORM_STRIDE as usize;
            data[off..off + std::mem::size_of::<Uniforms>()]
                .copy_from_slice(bytemuck::bytes_of(&u));
        }
        self.queue.write_buffer(&self.uniforms, 0, &data);
        let far = self.camera.far_m;
        self.target(w, h * n);
        let t = &self.targets[&(w, h * n)];
        let reversed = self.drawing == Drawing::Culled;
        let pipelines = match self.shading {
            Shading::Uniform => &self.pipelines,
            Shading::Reference => self
                .reference_pipelines
                .as_ref()
                .expect("set_shading builds the reference pipelines"),
        };
        let fragment = pipelines.fragment;
        let (pipeline, indices, clear_depth) = if reversed {
            (
                &pipelines.reversed,
                &self.indices_reversed,
                REVERSED_CLEAR_DEPTH,
            )
        } else {
            (&pipelines.in_order, &self.indices, 1.0)
        };
        let mut enc = self.device.create_command_encoder(&Default::default());
        {
            let sky = wgpu::Color {
                r: f64::from(SKY[0]),
                g: f64::from(SKY[1]),
                b: f64::from(SKY[2]),
                a: 1.0,
            };
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &t.color_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(sky),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &t.depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(clear_depth),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let mut ranges = Vec::new();
            let mut drawn = 0;
            pass.set_pipeline(pipeline);
            pass.set_vertex_buffer(0, self.vertices.slice(..));
            pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
            for i in 0..n {
                pass.set_viewport(0.0, (i * h) as f32, w as f32, h as f32, 0.0, 1.0);
                pass.set_scissor_rect(0, i * h, w, h);
                pass.set_bind_group(
                    0,
                    &self.bind_group,
                    &[(u64::from(i) * UNIFORM_STRIDE) as u32],
                );
                let pose = &poses[i as usize];
                let view = frustums[i as usize].as_ref();
                self.scene_chunks
                    .draws(pose.eye, pose.forward, far, view, &mut ranges);
                drawn += ranges.iter().map(|r| r.len() / 3).sum::<usize>();
                if reversed {
                    for r in ranges.drain(..).rev() {
                        pass.draw_indexed(reversed_range(&r, self.index_count), 0, 0..1);
                    }
                } else {
                    for r in ranges.drain(..) {
                        pass.draw_indexed(r, 0, 0..1);
                    }
                }
            }
            self.drawn_triangles = drawn;
        }
        self.last_fragment = Some(fragment);
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &t.color,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &t.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(t.padded_row),
                    rows_per_image: Some(t.height),
                },
            },
            wgpu::Extent3d {
                width: t.width,
                height: t.height,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([enc.finish()]);
        let slice = t.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Device(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Device(e.to_string()))?
            .map_err(|e| RenderError::Device(e.to_string()))?;
        let mut out = Vec::with_capacity(poses.len());
        {
            let mapped = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Device(e.to_string()))?;
            let row = t.padded_row as usize;
            for i in 0..n as usize {
                let mut rgb = Vec::with_capacity((w * h * 3) as usize);
                for y in 0..h as usize {
                    let start = (i * h as usize + y) * row;
                    let line = &mapped[start..start + w as usize * 4];
                    for px in line.chunks_exact(4) {
                        rgb.extend_from_slice(&px[..3]);
                    }
                }
                out.push(Image {
                    width: w,
                    height: h,
                    rgb,
                });
            }
        }
        t.readback.unmap();
        Ok(out)
    }

    /// The full camera frame (800x600 by default).
    pub fn render_frame(&mut self, pose: &CameraPose) -> Result<Image> {
        let (w, h) = (self.camera.width, self.camera.height);
        let proj = self.camera.full_projection();
        Ok(self
            .render_tiles(std::slice::from_ref(pose), &proj, w, h)?
            .remove(0))
    }

    /// The model input (66x200 by default) rendered directly: only the region below the
    /// horizon, at `supersample` times the size, box-filtered down.
    pub fn render_input(&mut self, pose: &CameraPose) -> Result<Image> {
        Ok(self.render_inputs(std::slice::from_ref(pose))?.remove(0))
    }

    /// Several model inputs in one submission (one atlas; much cheaper per frame on
    /// software rasterizers).
    pub fn render_inputs(&mut self, poses: &[CameraPose]) -> Result<Vec<Image>> {
        let k = self.camera.supersample;
        let (w, h) = (self.camera.input_width * k, self.camera.input_height * k);
        let proj = self.camera.input_projection();
        let tiles = self.render_tiles(poses, &proj, w, h)?;
        Ok(tiles.into_iter().map(|t| box_downsample(&t, k)).collect())
    }
}
