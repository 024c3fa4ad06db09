//! Off-screen depth + silhouette renderer (wgpu, no window).
//!
//! Each image ("scene") is a set of triangle meshes whose vertices are already in the OpenCV camera
//! frame. The renderer rasterises them with a pinhole projection derived exactly from
//! [`Intrinsics`] (pixel centres at integer coordinates, top-left pixel centre at (0, 0)), both
//! faces, and returns per pixel the camera z of the closest surface (metric depth, 0 = nothing),
//! the mask id of the mesh it belongs to (0 = background) and the body-part id of its triangle
//! (`dihgen_types::part`, 0 = none).
//!
//! Depth is exact: camera z is a perspective-correct varying written bit for bit to an `R32Uint`
//! target, while a reversed-z depth buffer only does the visibility test. Part ids are per triangle
//! without needing `primitive_index`: each mesh is drawn as runs of consecutive triangles with the
//! same part, one draw per run, whose instance attribute carries the mask and part id (a third,
//! `R8Uint` target receives the part; it exists only with [`RenderOptions::parts`]). Runs keep the
//! triangle order, so ties resolve like the CPU rasteriser; a mesh sorted by part needs few draws.
//!
//! Many images go into one submission (one texture-array layer per image, one copy per batch into
//! a mappable staging buffer), and [`Renderer::submit`] / [`Renderer::wait`] let the caller
//! overlap its own work with rendering:
//!
//! ```text
//! let mut ticket = renderer.submit(&batch0)?;
//! loop {
//!     prepare batch n + 1 (skinning), post-process batch n - 1 (labels, PNG) ...
//!     let frames = renderer.wait(ticket)?;      // batch n
//!     ticket = renderer.submit(&batch_n_plus_1)?;
//!     hand `frames` on ...
//! }
//! ```
//!
//! Several tickets may be in flight (each holds its own staging buffer), but lavapipe runs one
//! submission at a time and blocks a second `submit` until the first finished, so on the CPU the
//! overlap has to come from the caller's work between `submit` and `wait`.
//!
//! [`SoftRenderer`] is a CPU rasteriser with the same conventions and outputs (checked against this
//! renderer in tests/render.rs); on CPU-only machines it is several times cheaper than lavapipe.
//!
//! Runs on any wgpu adapter: a hardware GPU when present, otherwise Mesa's lavapipe (Vulkan on the
//! CPU), otherwise the GL backend (llvmpipe). `WGPU_BACKEND`, `WGPU_ADAPTER_NAME` and
//! `WGPU_POWER_PREF` override the choice.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, ensure, Context, Result};
use glam::Vec3;

use dihgen_types::camera::Intrinsics;

mod soft;
pub use soft::SoftRenderer;

const SHADER: &str = include_str!("../../../shaders/depth.wgsl");
/// Camera z as raw f32 bits (R32Float is not renderable on every backend).
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
const MASK_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Uint;
const PART_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Uint;
const ZBUF_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const VERTEX_STRIDE: u64 = 12;

/// Renderer settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Near clipping distance along the optical axis, meters.
    pub near: f32,
    /// Far clipping distance along the optical axis, meters.
    pub far: f32,
    /// Most images rasterised per texture array; larger batches are split into several rounds
    /// inside one submission. Bounds GPU memory (about 9 bytes per pixel per layer, 10 with
    /// parts).
    pub max_layers: u32,
    /// Skip triangles facing away from the camera (counter-clockwise seen from outside is front).
    /// About halves the rasteriser's work, but is only correct for closed, consistently wound
    /// meshes: through holes it shows what lies behind instead of the inner surface.
    pub cull_back_faces: bool,
    /// Render the part map ([`Frame::parts`]); without it `Frame::parts` stays empty.
    pub parts: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            near: 0.05,
            far: 50.0,
            max_layers: 32,
            cull_back_faces: false,
            parts: true,
        }
    }
}

/// One triangle mesh of a scene, borrowed from the caller.
#[derive(Debug, Clone, Copy)]
pub struct MeshRef<'a> {
    /// Vertex positions in the OpenCV camera frame, meters.
    pub positions: &'a [Vec3],
    /// Triangle list: three indices into `positions` per triangle.
    pub indices: &'a [u32],
    /// Mask value of this mesh (1-based person number; 0 is reserved for background).
    pub mask_id: u8,
    /// Part id of every triangle (one per three indices), or empty for a mesh without parts
    /// (its pixels get part 0). Runs of equal ids are drawn together, so a mesh sorted by part
    /// renders fastest.
    pub parts: &'a [u8],
}

/// Everything drawn into one image.
#[derive(Debug, Clone, Default)]
pub struct Scene<'a> {
    /// The meshes, drawn in order; the closest surface wins, ties go to the earlier mesh.
    pub meshes: Vec<MeshRef<'a>>,
}

/// One rendered image, row-major, `width × height` of the intrinsics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    /// Camera z of the closest surface in meters, 0 where there is none.
    pub depth: Vec<f32>,
    /// Mask id of the closest surface, 0 = background.
    pub mask: Vec<u8>,
    /// Part id of the closest surface's triangle, 0 = none; empty unless
    /// [`RenderOptions::parts`] is set.
    pub parts: Vec<u8>,
}

/// A submitted batch; redeem it with [`Renderer::wait`] or [`Renderer::wait_into`].
#[must_use = "a ticket holds a staging buffer until it is waited for"]
#[derive(Debug)]
pub struct Ticket {
    renderer: u64,
    serial: u64,
    images: usize,
    pending: Option<(usize, wgpu::SubmissionIndex)>,
}

impl Ticket {
    /// Number of images in the batch.
    pub fn len(&self) -> usize {
        self.images
    }

    /// True for a batch without images.
    pub fn is_empty(&self) -> bool {
        self.images == 0
    }
}

/// Cumulative wall-clock time spent in the renderer's phases, for profiling.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RenderStats {
    pub images: u64,
    pub batches: u64,
    /// Validating and copying vertices, indices and per-draw ids into upload memory.
    pub upload: Duration,
    /// Recording the render passes and copies, and submitting them.
    pub encode: Duration,
    /// Blocked in [`Renderer::wait`] until the GPU finished drawing and copying to staging.
    pub gpu_wait: Duration,
    /// Copying the mapped staging memory into [`Frame`]s.
    pub unpack: Duration,
}

static NEXT_RENDERER_ID: AtomicU64 = AtomicU64::new(1);

type MapResult = Arc<Mutex<Option<std::result::Result<(), wgpu::BufferAsyncError>>>>;

/// A readback buffer and the batch that owns it.
struct Slot {
    buffer: Option<wgpu::Buffer>,
    capacity: u64,
    busy: Option<(u64, MapResult)>,
}

/// The render targets: one array layer per image of a round.
struct Targets {
    layers: u32,
    depth: wgpu::Texture,
    mask: wgpu::Texture,
    /// Only with [`RenderOptions::parts`].
    parts: Option<wgpu::Texture>,
    views: Vec<LayerViews>,
    _zbuf: wgpu::Texture,
}

/// The views of one array layer of the [`Targets`].
struct LayerViews {
    depth: wgpu::TextureView,
    mask: wgpu::TextureView,
    parts: Option<wgpu::TextureView>,
    zbuf: wgpu::TextureView,
}

/// A growable GPU buffer.
struct GpuBuffer {
    buffer: Option<wgpu::Buffer>,
    capacity: u64,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl GpuBuffer {
    fn new(usage: wgpu::BufferUsages, label: &'static str) -> Self {
        Self {
            buffer: None,
            capacity: 0,
            usage,
            label,
        }
    }

    /// Makes room for `size` bytes (growing by doubling) and returns the buffer.
    fn reserve(&mut self, device: &wgpu::Device, size: u64) -> &wgpu::Buffer {
        if self.buffer.is_none() || self.capacity < size {
            let capacity = size.max(4096).next_power_of_two();
            self.buffer = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: capacity,
                usage: self.usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
            self.capacity = capacity;
        }
        self.buffer.as_ref().expect("buffer allocated above")
    }
}

/// One draw call: a run of a mesh's triangles (all of one part) in the shared vertex/index
/// buffers. Its instance index is its position in the batch's draw list.
#[derive(Debug, Clone, Copy)]
struct Draw {
    first_index: u32,
    index_count: u32,
    base_vertex: i32,
}

/// Off-screen depth + silhouette renderer for one camera.
pub struct Renderer {
    id: u64,
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    intrinsics: Intrinsics,
    options: RenderOptions,
    max_layers: u32,
    /// Most images per submission: as many as the adapter's largest buffer holds for readback.
    max_batch: usize,
    /// The adapter's largest buffer, bytes.
    max_buffer: u64,
    pipeline: wgpu::RenderPipeline,
    targets: Option<Targets>,
    vertices: GpuBuffer,
    indices: GpuBuffer,
    instances: GpuBuffer,
    slots: Vec<Slot>,
    next_serial: u64,
    error: Arc<Mutex<Option<String>>>,
    stats: RenderStats,
    // Per-batch scratch, kept to avoid reallocation.
    draws: Vec<Draw>,
    scene_draws: Vec<std::ops::Range<usize>>,
    /// Per draw: `mask | part << 8`, the instance attribute.
    draw_ids: Vec<u32>,
    index_sources: Vec<(usize, usize, u32)>,
}

/// Bytes per row of a `width`-texel row with `texel` bytes, padded for buffer copies.
fn padded_row(width: u32, texel: u32) -> u32 {
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    (width * texel).div_ceil(align) * align
}

/// Readback bytes of one image: depth, mask and, when enabled, part rows.
fn staging_per_image(k: &Intrinsics, options: &RenderOptions) -> u64 {
    let byte_planes = if options.parts { 2 } else { 1 };
    u64::from(k.height)
        * (u64::from(padded_row(k.width, 4)) + byte_planes * u64::from(padded_row(k.width, 1)))
}

/// Clip-space coefficients `[kx, bx, ky, by, za, zb]` of the shader for these intrinsics.
///
/// OpenCV pixel u has its centre at framebuffer x = u + 0.5; NDC x = 2·x_fb/W − 1 and
/// NDC y = 1 − 2·y_fb/H (wgpu's y points up). Multiplying by w = z gives the linear forms below.
/// Depth is reversed: z = near maps to 1 and z = far to 0.
pub(crate) fn clip_coefficients(k: &Intrinsics, near: f32, far: f32) -> [f64; 6] {
    let (w, h) = (f64::from(k.width), f64::from(k.height));
    let (n, f) = (f64::from(near), f64::from(far));
    [
        2.0 * f64::from(k.fx) / w,
        2.0 * (f64::from(k.cx) + 0.5) / w - 1.0,
        -2.0 * f64::from(k.fy) / h,
        1.0 - 2.0 * (f64::from(k.cy) + 0.5) / h,
        -n / (f - n),
        n * f / (f - n),
    ]
}

/// Preference order of device types (lower is better).
fn device_rank(kind: wgpu::DeviceType, power: Option<wgpu::PowerPreference>) -> u32 {
    use wgpu::DeviceType::*;
    match (kind, power) {
        (IntegratedGpu, Some(wgpu::PowerPreference::LowPower)) => 0,
        (DiscreteGpu, _) => 1,
        (IntegratedGpu, _) => 2,
        (VirtualGpu, _) => 3,
        (Other, _) => 4,
        (Cpu, _) => 5,
    }
}

/// Whether the adapter can render and read back our target formats.
fn adapter_usable(adapter: &wgpu::Adapter) -> bool {
    [DEPTH_FORMAT, MASK_FORMAT, PART_FORMAT]
        .iter()
        .all(|&format| {
            let usages = adapter.get_texture_format_features(format).allowed_usages;
            usages.contains(wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC)
        })
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

/// The graphics adapter wgpu renders on when it is a hardware GPU (discrete or integrated), as
/// its description; `None` when the best usable adapter is a software rasteriser (lavapipe,
/// llvmpipe) or there is none. The same choice as [`Renderer::new`], env overrides included.
pub fn hardware_adapter() -> Option<String> {
    let adapter = select_adapter().ok()?;
    let info = adapter.get_info();
    matches!(
        info.device_type,
        wgpu::DeviceType::DiscreteGpu | wgpu::DeviceType::IntegratedGpu
    )
    .then(|| describe(&info))
}

/// Picks an adapter: env overrides first, then hardware GPUs, then any adapter (lavapipe), then GL.
fn select_adapter() -> Result<wgpu::Adapter> {
    let env_backends = wgpu::Backends::from_env();
    let wanted_name = std::env::var("WGPU_ADAPTER_NAME")
        .ok()
        .map(|s| s.trim().to_lowercase())
        .filter(|s| !s.is_empty());
    let power = wgpu::PowerPreference::from_env();
    let rounds = match env_backends {
        Some(b) => vec![b],
        None => vec![wgpu::Backends::PRIMARY, wgpu::Backends::GL],
    };
    let mut seen = Vec::new();
    for backends in rounds {
        let instance = wgpu::Instance::new(
            &wgpu::InstanceDescriptor {
                backends,
                ..Default::default()
            }
            .with_env(),
        );
        let mut candidates: Vec<wgpu::Adapter> = Vec::new();
        for adapter in instance.enumerate_adapters(backends) {
            let info = adapter.get_info();
            seen.push(describe(&info));
            let name_ok = wanted_name
                .as_ref()
                .is_none_or(|n| info.name.to_lowercase().contains(n));
            if name_ok && adapter_usable(&adapter) {
                candidates.push(adapter);
            }
        }
        // Stable sort keeps the enumeration order among equals, so the choice is deterministic.
        candidates.sort_by_key(|a| device_rank(a.get_info().device_type, power));
        if let Some(best) = candidates.into_iter().next() {
            return Ok(best);
        }
    }
    if let Some(name) = wanted_name {
        bail!(
            "WGPU_ADAPTER_NAME={name:?} matches no usable graphics adapter; adapters found: {}",
            if seen.is_empty() {
                "none".to_string()
            } else {
                seen.join(", ")
            }
        );
    }
    if !seen.is_empty() {
        bail!(
            "no graphics adapter can render R32Uint/R8Uint targets; adapters found: {}",
            seen.join(", ")
        );
    }
    bail!(
        "no graphics adapter found{}. Install Mesa's Vulkan drivers for CPU rendering through \
         lavapipe (Debian/Ubuntu: `sudo apt install mesa-vulkan-drivers`) or a GPU driver",
        match env_backends {
            Some(b) => format!(" for WGPU_BACKEND backends {b:?}"),
            None => String::new(),
        }
    )
}

impl Renderer {
    /// Opens a graphics device and builds the pipeline for this camera.
    pub fn new(intrinsics: Intrinsics, options: RenderOptions) -> Result<Renderer> {
        let k = intrinsics;
        validate_setup(&k, &options)?;

        let adapter = select_adapter()?;
        let info = adapter.get_info();
        if info.device_type == wgpu::DeviceType::Cpu {
            keep_freed_memory();
        }
        let limits = adapter.limits();
        ensure!(
            k.width <= limits.max_texture_dimension_2d
                && k.height <= limits.max_texture_dimension_2d,
            "render: image size {}×{} exceeds the adapter's limit of {} ({})",
            k.width,
            k.height,
            limits.max_texture_dimension_2d,
            describe(&info)
        );
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("dihgen render"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .with_context(|| format!("render: cannot open device on {}", describe(&info)))?;

        let error = Arc::new(Mutex::new(None::<String>));
        let sink = error.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut slot = sink.lock().unwrap_or_else(|p| p.into_inner());
            if slot.is_none() {
                *slot = Some(e.to_string());
            }
        }));

        // One readback buffer holds a batch's depth, masks and parts: the largest buffer bounds
        // the batch, and an image that does not fit alone cannot be rendered here at all.
        let per_image = staging_per_image(&k, &options);
        ensure!(
            per_image <= limits.max_buffer_size,
            "render: one {}×{} image needs a readback buffer of {} MiB, more than the largest \
             buffer of {} MiB that {} allows; render a smaller --resolution, or use \
             --renderer cpu (no such limit)",
            k.width,
            k.height,
            per_image >> 20,
            limits.max_buffer_size >> 20,
            describe(&info)
        );
        let max_batch = (limits.max_buffer_size / per_image).max(1) as usize;
        let pipeline = build_pipeline(&device, &k, &options);
        let max_layers = options
            .max_layers
            .min(limits.max_texture_array_layers)
            .max(1);
        let renderer = Renderer {
            id: NEXT_RENDERER_ID.fetch_add(1, Ordering::Relaxed),
            device,
            queue,
            info,
            intrinsics: k,
            options,
            max_layers,
            max_batch,
            max_buffer: limits.max_buffer_size,
            pipeline,
            targets: None,
            vertices: GpuBuffer::new(wgpu::BufferUsages::VERTEX, "render vertices"),
            indices: GpuBuffer::new(wgpu::BufferUsages::INDEX, "render indices"),
            instances: GpuBuffer::new(wgpu::BufferUsages::VERTEX, "render draw ids"),
            slots: Vec::new(),
            next_serial: 0,
            error,
            stats: RenderStats::default(),
            draws: Vec::new(),
            scene_draws: Vec::new(),
            draw_ids: Vec::new(),
            index_sources: Vec::new(),
        };
        renderer.check_device("creating the pipeline")?;
        Ok(renderer)
    }

    /// Adapter name, backend and device type, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, Cpu)".
    pub fn device_description(&self) -> String {
        describe(&self.info)
    }

    /// The camera this renderer draws for.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// The options it was built with.
    pub fn options(&self) -> &RenderOptions {
        &self.options
    }

    /// Cumulative phase timings since creation or the last [`Renderer::reset_stats`].
    pub fn stats(&self) -> RenderStats {
        self.stats
    }

    /// Zeroes the phase timings.
    pub fn reset_stats(&mut self) {
        self.stats = RenderStats::default();
    }

    /// Most images one [`submit`](Self::submit) takes at this image size: as many as the
    /// adapter's largest buffer holds for readback (a GPU typically allows thousands at 512×424,
    /// and 5 at 8192×8192 with a 2 GiB limit, 6 without parts).
    pub fn max_batch(&self) -> usize {
        self.max_batch
    }

    /// Renders a batch and waits for it: `wait(submit(scenes))`.
    pub fn render(&mut self, scenes: &[Scene]) -> Result<Vec<Frame>> {
        let ticket = self.submit(scenes)?;
        self.wait(ticket)
    }

    /// Uploads and submits a batch without waiting for it.
    ///
    /// Do other work, then redeem the ticket with [`Renderer::wait`] (see the module docs). Each
    /// ticket in flight holds its own staging buffer (allocated on first use, then reused).
    pub fn submit(&mut self, scenes: &[Scene]) -> Result<Ticket> {
        let serial = self.next_serial;
        self.next_serial += 1;
        ensure!(
            scenes.len() <= self.max_batch,
            "render: a batch of {} images is more than the {} that one readback buffer of {} \
             holds at {}×{}; submit at most max_batch() images",
            scenes.len(),
            self.max_batch,
            describe(&self.info),
            self.intrinsics.width,
            self.intrinsics.height
        );
        if scenes.is_empty() {
            return Ok(Ticket {
                renderer: self.id,
                serial,
                images: 0,
                pending: None,
            });
        }
        let t0 = Instant::now();
        self.upload(scenes)?;
        let t1 = Instant::now();

        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        let (row_d, row_m) = (padded_row(w, 4), padded_row(w, 1));
        let image_d = u64::from(row_d) * u64::from(h);
        let image_m = u64::from(row_m) * u64::from(h);
        let n = scenes.len() as u64;
        // Layout: all depth images, then all masks, then all part maps (same rows as the masks).
        let staging_size = n * staging_per_image(&self.intrinsics, &self.options);

        let slot = match self.slots.iter().position(|s| s.busy.is_none()) {
            Some(i) => i,
            None => {
                self.slots.push(Slot {
                    buffer: None,
                    capacity: 0,
                    busy: None,
                });
                self.slots.len() - 1
            }
        };
        if self.slots[slot].buffer.is_none() || self.slots[slot].capacity < staging_size {
            let capacity = staging_size
                .next_power_of_two()
                .min(self.max_buffer)
                .max(staging_size);
            self.slots[slot].buffer = Some(self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("render staging"),
                size: capacity,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            }));
            self.slots[slot].capacity = capacity;
        }
        let layers_needed = (scenes.len() as u32).min(self.max_layers);
        self.ensure_targets(layers_needed);

        let targets = self.targets.as_ref().expect("targets allocated above");
        let staging = self.slots[slot]
            .buffer
            .as_ref()
            .expect("staging allocated above");
        let vertices = self
            .vertices
            .buffer
            .as_ref()
            .expect("vertex buffer allocated in upload");
        let indices = self
            .indices
            .buffer
            .as_ref()
            .expect("index buffer allocated in upload");
        let instances = self
            .instances
            .buffer
            .as_ref()
            .expect("draw id buffer allocated in upload");
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("render batch"),
            });
        for (round, chunk) in scenes.chunks(targets.layers as usize).enumerate() {
            let first = round * targets.layers as usize;
            for (layer, _) in chunk.iter().enumerate() {
                let views = &targets.views[layer];
                let cleared = |view| {
                    Some(wgpu::RenderPassColorAttachment {
                        view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                            store: wgpu::StoreOp::Store,
                        },
                    })
                };
                let attachments = [
                    cleared(&views.depth),
                    cleared(&views.mask),
                    views.parts.as_ref().and_then(cleared),
                ];
                let color_count = if views.parts.is_some() { 3 } else { 2 };
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("render image"),
                    color_attachments: &attachments[..color_count],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &views.zbuf,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(0.0),
                            store: wgpu::StoreOp::Discard,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                });
                let draws = &self.draws[self.scene_draws[first + layer].clone()];
                if draws.is_empty() {
                    continue;
                }
                pass.set_pipeline(&self.pipeline);
                pass.set_vertex_buffer(0, vertices.slice(..));
                pass.set_vertex_buffer(1, instances.slice(..));
                pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
                let draw0 = self.scene_draws[first + layer].start as u32;
                for (i, d) in draws.iter().enumerate() {
                    let instance = draw0 + i as u32;
                    pass.draw_indexed(
                        d.first_index..d.first_index + d.index_count,
                        d.base_vertex,
                        instance..instance + 1,
                    );
                }
            }
            let count = chunk.len() as u32;
            let extent = wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: count,
            };
            let depth_at = first as u64 * image_d;
            let mask_at = n * image_d + first as u64 * image_m;
            encoder.copy_texture_to_buffer(
                whole(&targets.depth),
                staging_layout(staging, depth_at, row_d, h),
                extent,
            );
            encoder.copy_texture_to_buffer(
                whole(&targets.mask),
                staging_layout(staging, mask_at, row_m, h),
                extent,
            );
            if let Some(parts) = &targets.parts {
                let parts_at = n * (image_d + image_m) + first as u64 * image_m;
                encoder.copy_texture_to_buffer(
                    whole(parts),
                    staging_layout(staging, parts_at, row_m, h),
                    extent,
                );
            }
        }
        let submission = self.queue.submit(Some(encoder.finish()));
        let result: MapResult = Arc::new(Mutex::new(None));
        let sink = result.clone();
        staging.map_async(wgpu::MapMode::Read, 0..staging_size, move |r| {
            *sink.lock().unwrap_or_else(|p| p.into_inner()) = Some(r);
        });
        self.slots[slot].busy = Some((serial, result));
        let t2 = Instant::now();
        self.stats.upload += t1 - t0;
        self.stats.encode += t2 - t1;
        self.stats.batches += 1;
        self.stats.images += n;
        self.check_device("submitting a batch")?;
        Ok(Ticket {
            renderer: self.id,
            serial,
            images: scenes.len(),
            pending: Some((slot, submission)),
        })
    }

    /// Waits for a submitted batch and returns its frames, in scene order.
    pub fn wait(&mut self, ticket: Ticket) -> Result<Vec<Frame>> {
        let mut frames = Vec::new();
        self.wait_into(ticket, &mut frames)?;
        Ok(frames)
    }

    /// Like [`Renderer::wait`], but writes into `frames`, reusing its allocations.
    pub fn wait_into(&mut self, ticket: Ticket, frames: &mut Vec<Frame>) -> Result<()> {
        ensure!(
            ticket.renderer == self.id,
            "render: ticket belongs to another renderer"
        );
        frames.resize_with(ticket.images, Frame::default);
        let Some((slot, submission)) = ticket.pending else {
            return Ok(());
        };
        let t0 = Instant::now();
        let result = match &self.slots[slot].busy {
            Some((serial, result)) if *serial == ticket.serial => result.clone(),
            _ => bail!("render: ticket {} was already redeemed", ticket.serial),
        };
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .map_err(|e| anyhow!("render: waiting for the GPU failed: {e}"))?;
        let mut outcome = result.lock().unwrap_or_else(|p| p.into_inner()).take();
        while outcome.is_none() {
            self.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| anyhow!("render: waiting for the GPU failed: {e}"))?;
            outcome = result.lock().unwrap_or_else(|p| p.into_inner()).take();
        }
        let t1 = Instant::now();
        self.slots[slot].busy = None;
        self.check_device("rendering a batch")?;
        outcome
            .expect("loop exits with an outcome")
            .map_err(|e| anyhow!("render: mapping the readback buffer failed: {e}"))?;

        let (w, h) = (
            self.intrinsics.width as usize,
            self.intrinsics.height as usize,
        );
        let (row_d, row_m) = (
            padded_row(w as u32, 4) as usize,
            padded_row(w as u32, 1) as usize,
        );
        let n = ticket.images;
        let staging = self.slots[slot]
            .buffer
            .as_ref()
            .expect("busy slot has a buffer");
        {
            let size = n as u64 * staging_per_image(&self.intrinsics, &self.options);
            let view = staging.slice(0..size).get_mapped_range();
            let bytes: &[u8] = &view;
            let (depth_bytes, byte_planes) = bytes.split_at(n * h * row_d);
            let (mask_bytes, part_bytes) = byte_planes.split_at(n * h * row_m);
            for (i, frame) in frames.iter_mut().enumerate() {
                frame.depth.resize(w * h, 0.0);
                frame.mask.resize(w * h, 0);
                let src_d = &depth_bytes[i * h * row_d..(i + 1) * h * row_d];
                let dst_d: &mut [u8] = bytemuck::cast_slice_mut(&mut frame.depth);
                unpad(src_d, row_d, dst_d, w * 4);
                let src_m = &mask_bytes[i * h * row_m..(i + 1) * h * row_m];
                unpad(src_m, row_m, &mut frame.mask, w);
                if self.options.parts {
                    frame.parts.resize(w * h, 0);
                    let src_p = &part_bytes[i * h * row_m..(i + 1) * h * row_m];
                    unpad(src_p, row_m, &mut frame.parts, w);
                } else {
                    frame.parts.clear();
                }
            }
        }
        staging.unmap();
        self.stats.gpu_wait += t1 - t0;
        self.stats.unpack += t1.elapsed();
        Ok(())
    }

    /// Validates the batch and writes its geometry into the shared buffers.
    fn upload(&mut self, scenes: &[Scene]) -> Result<()> {
        self.draws.clear();
        self.scene_draws.clear();
        self.draw_ids.clear();
        self.index_sources.clear();
        let (mut vertex_count, mut index_count) = (0usize, 0usize);
        for (s, scene) in scenes.iter().enumerate() {
            let start = self.draws.len();
            for (m, mesh) in scene.meshes.iter().enumerate() {
                validate_mesh(s, m, mesh)?;
                let place = || format!("render: scene {s}, mesh {m}");
                let base_vertex = i32::try_from(vertex_count)
                    .map_err(|_| anyhow!("{}: batch exceeds 2^31 vertices", place()))?;
                // Meshes of one batch that share an index slice (the same character) share its
                // upload; the borrow guarantees the data cannot change during this call.
                let key = (mesh.indices.as_ptr() as usize, mesh.indices.len());
                let first_index = match self.index_sources.iter().find(|e| (e.0, e.1) == key) {
                    Some(e) => e.2,
                    None => {
                        // Checked per mesh, so that the run offsets below cannot overflow.
                        let end = index_count + mesh.indices.len();
                        ensure!(
                            u32::try_from(end).is_ok(),
                            "{}: batch exceeds 2^32 indices",
                            place()
                        );
                        let first = index_count as u32;
                        self.index_sources.push((key.0, key.1, first));
                        index_count = end;
                        first
                    }
                };
                vertex_count += mesh.positions.len();
                let mask = u32::from(mesh.mask_id);
                if !self.options.parts || mesh.parts.is_empty() {
                    self.draws.push(Draw {
                        first_index,
                        index_count: mesh.indices.len() as u32,
                        base_vertex,
                    });
                    self.draw_ids.push(mask);
                    continue;
                }
                // One draw per run of equal part ids, in triangle order (ties: first drawn).
                let mut triangle = 0u32;
                for run in mesh.parts.chunk_by(|a, b| a == b) {
                    let triangles = run.len() as u32;
                    self.draws.push(Draw {
                        first_index: first_index + 3 * triangle,
                        index_count: 3 * triangles,
                        base_vertex,
                    });
                    self.draw_ids.push(mask | (u32::from(run[0]) << 8));
                    triangle += triangles;
                }
            }
            self.scene_draws.push(start..self.draws.len());
        }

        let device = &self.device;
        let vbytes = (vertex_count as u64 * VERTEX_STRIDE).max(VERTEX_STRIDE);
        let vbuf = self.vertices.reserve(device, vbytes);
        let ibuf = self
            .indices
            .reserve(device, (index_count as u64 * 4).max(4));
        let mbuf = self
            .instances
            .reserve(device, (self.draw_ids.len() as u64 * 4).max(4));
        if let Some(size) = wgpu::BufferSize::new(vertex_count as u64 * VERTEX_STRIDE) {
            let mut view = self
                .queue
                .write_buffer_with(vbuf, 0, size)
                .ok_or_else(|| anyhow!("render: cannot stage {size} bytes of vertices"))?;
            let mut at = 0;
            for mesh in scenes.iter().flat_map(|s| &s.meshes) {
                let bytes: &[u8] = bytemuck::cast_slice(mesh.positions);
                view[at..at + bytes.len()].copy_from_slice(bytes);
                at += bytes.len();
            }
        }
        if let Some(size) = wgpu::BufferSize::new(index_count as u64 * 4) {
            let mut view = self
                .queue
                .write_buffer_with(ibuf, 0, size)
                .ok_or_else(|| anyhow!("render: cannot stage {size} bytes of indices"))?;
            let mut sources = self.index_sources.iter();
            for mesh in scenes.iter().flat_map(|s| &s.meshes) {
                let key = (mesh.indices.as_ptr() as usize, mesh.indices.len());
                // index_sources lists the distinct slices in first-use order.
                if let Some(&(p, l, first)) = sources.as_slice().first() {
                    if (p, l) == key {
                        sources.next();
                        let bytes: &[u8] = bytemuck::cast_slice(mesh.indices);
                        let at = first as usize * 4;
                        view[at..at + bytes.len()].copy_from_slice(bytes);
                    }
                }
            }
        }
        if !self.draw_ids.is_empty() {
            self.queue
                .write_buffer(mbuf, 0, bytemuck::cast_slice(&self.draw_ids));
        }
        Ok(())
    }

    /// Allocates the render targets with at least `layers` array layers (up to `max_layers`).
    fn ensure_targets(&mut self, layers: u32) {
        if self.targets.as_ref().is_some_and(|t| t.layers >= layers) {
            return;
        }
        let layers = layers.next_power_of_two().min(self.max_layers);
        let size = wgpu::Extent3d {
            width: self.intrinsics.width,
            height: self.intrinsics.height,
            depth_or_array_layers: layers,
        };
        let make = |format, usage, label| {
            self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let depth = make(DEPTH_FORMAT, color, "render depth");
        let mask = make(MASK_FORMAT, color, "render mask");
        let parts = self
            .options
            .parts
            .then(|| make(PART_FORMAT, color, "render parts"));
        let zbuf = make(
            ZBUF_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
            "render z-buffer",
        );
        let layer_view = |t: &wgpu::Texture, l: u32| {
            t.create_view(&wgpu::TextureViewDescriptor {
                dimension: Some(wgpu::TextureViewDimension::D2),
                base_array_layer: l,
                array_layer_count: Some(1),
                ..Default::default()
            })
        };
        let views = (0..layers)
            .map(|l| LayerViews {
                depth: layer_view(&depth, l),
                mask: layer_view(&mask, l),
                parts: parts.as_ref().map(|p| layer_view(p, l)),
                zbuf: layer_view(&zbuf, l),
            })
            .collect();
        self.targets = Some(Targets {
            layers,
            depth,
            mask,
            parts,
            views,
            _zbuf: zbuf,
        });
    }

    /// Turns a recorded wgpu validation or device error into an `Err`.
    fn check_device(&self, what: &str) -> Result<()> {
        match self.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
            Some(e) => Err(anyhow!(
                "render: GPU error while {what} on {}: {e}",
                describe(&self.info)
            )),
            None => Ok(()),
        }
    }
}

/// Checks a mesh before drawing: mask id, index count and range, finite vertices.
fn validate_mesh(s: usize, m: usize, mesh: &MeshRef) -> Result<()> {
    let place = || format!("render: scene {s}, mesh {m}");
    ensure!(
        mesh.mask_id != 0,
        "{}: mask id 0 is reserved for background",
        place()
    );
    ensure!(
        mesh.indices.len().is_multiple_of(3),
        "{}: index count {} is not a multiple of 3",
        place(),
        mesh.indices.len()
    );
    if let Some(&max) = mesh.indices.iter().max() {
        ensure!(
            (max as usize) < mesh.positions.len(),
            "{}: index {max} out of range for {} vertices",
            place(),
            mesh.positions.len()
        );
    }
    ensure!(
        mesh.parts.is_empty() || mesh.parts.len() * 3 == mesh.indices.len(),
        "{}: {} part ids for {} triangles",
        place(),
        mesh.parts.len(),
        mesh.indices.len() / 3
    );
    if let Some(v) = mesh.positions.iter().position(|p| !p.is_finite()) {
        bail!(
            "{}: vertex {v} is not finite ({})",
            place(),
            mesh.positions[v]
        );
    }
    Ok(())
}

/// Checks the camera and options shared by both renderers.
fn validate_setup(k: &Intrinsics, options: &RenderOptions) -> Result<()> {
    ensure!(
        k.width > 0 && k.height > 0,
        "render: image size {}×{} is empty",
        k.width,
        k.height
    );
    ensure!(
        [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite()) && k.fx > 0.0 && k.fy > 0.0,
        "render: intrinsics need finite values and fx, fy > 0 (got {k:?})"
    );
    ensure!(
        options.near.is_finite() && options.near > 0.0 && options.far > options.near,
        "render: need 0 < near < far (got near {} m, far {} m)",
        options.near,
        options.far
    );
    ensure!(
        options.max_layers > 0,
        "render: max_layers must be at least 1"
    );
    Ok(())
}

/// Stops glibc from handing freed heap memory back to the OS after every image.
///
/// The CPU rasteriser allocates and frees several megabytes of triangle bins per image; with glibc's
/// default trimming each image then pays for fresh zeroed pages (measured: ~1,700 page faults and
/// about a fifth of the render CPU time per 28k-triangle image). Raising the trim and mmap
/// thresholds keeps that memory in the process instead. Process-wide; skipped when the user set
/// `MALLOC_TRIM_THRESHOLD_` or `MALLOC_MMAP_THRESHOLD_` themselves, and a no-op off glibc.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_THRESHOLD: i32 = -3;
        extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        let user_set = ["MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_"]
            .iter()
            .any(|v| std::env::var_os(v).is_some());
        if !user_set {
            // SAFETY: mallopt only changes glibc allocator tunables; it is thread-safe and takes
            // plain integers. 32 MiB is glibc's largest allowed mmap threshold on 64-bit targets.
            unsafe {
                mallopt(M_MMAP_THRESHOLD, 32 << 20);
                mallopt(M_TRIM_THRESHOLD, 512 << 20);
            }
        }
    }
}

/// Copies `rows` of `width` bytes out of a buffer with `stride`-byte rows.
fn unpad(src: &[u8], stride: usize, dst: &mut [u8], width: usize) {
    if stride == width {
        dst.copy_from_slice(&src[..dst.len()]);
    } else {
        for (d, s) in dst.chunks_exact_mut(width).zip(src.chunks_exact(stride)) {
            d.copy_from_slice(&s[..width]);
        }
    }
}

/// The copy source covering all layers of a render target.
fn whole(texture: &wgpu::Texture) -> wgpu::TexelCopyTextureInfo<'_> {
    wgpu::TexelCopyTextureInfo {
        texture,
        mip_level: 0,
        origin: wgpu::Origin3d::ZERO,
        aspect: wgpu::TextureAspect::All,
    }
}

/// The copy destination at `offset` with `row`-byte rows and `rows` rows per image.
fn staging_layout(
    buffer: &wgpu::Buffer,
    offset: u64,
    row: u32,
    rows: u32,
) -> wgpu::TexelCopyBufferInfo<'_> {
    wgpu::TexelCopyBufferInfo {
        buffer,
        layout: wgpu::TexelCopyBufferLayout {
            offset,
            bytes_per_row: Some(row),
            rows_per_image: Some(rows),
        },
    }
}

fn build_pipeline(
    device: &wgpu::Device,
    k: &Intrinsics,
    o: &RenderOptions,
) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("depth.wgsl"),
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let c = clip_coefficients(k, o.near, o.far);
    let constants = [
        ("kx", c[0]),
        ("bx", c[1]),
        ("ky", c[2]),
        ("by", c[3]),
        ("za", c[4]),
        ("zb", c[5]),
    ];
    let compilation_options = wgpu::PipelineCompilationOptions {
        constants: &constants,
        zero_initialize_workgroup_memory: false,
    };
    let buffers = [
        wgpu::VertexBufferLayout {
            array_stride: VERTEX_STRIDE,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &[wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x3,
                offset: 0,
                shader_location: 0,
            }],
        },
        wgpu::VertexBufferLayout {
            array_stride: 4,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &[wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Uint32,
                offset: 0,
                shader_location: 1,
            }],
        },
    ];
    let target = |format| {
        Some(wgpu::ColorTargetState {
            format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })
    };
    let all_targets = [
        target(DEPTH_FORMAT),
        target(MASK_FORMAT),
        target(PART_FORMAT),
    ];
    // Without parts, an entry point that writes no part target, so the pass needs none.
    let (label, entry_point, targets) = if o.parts {
        ("depth + mask + parts", "fs_parts", &all_targets[..])
    } else {
        ("depth + mask", "fs_main", &all_targets[..2])
    };
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: compilation_options.clone(),
            buffers: &buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            strip_index_format: None,
            front_face: wgpu::FrontFace::Ccw,
            cull_mode: o.cull_back_faces.then_some(wgpu::Face::Back),
            unclipped_depth: false,
            polygon_mode: wgpu::PolygonMode::Fill,
            conservative: false,
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: ZBUF_FORMAT,
            depth_write_enabled: true,
            depth_compare: wgpu::CompareFunction::Greater,
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        }),
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(entry_point),
            compilation_options,
            targets,
        }),
        multiview: None,
        cache: None,
    })
}

/// A closed UV ellipsoid with `segments` × `rings` quads: `(positions, triangle indices)`.
///
/// Handy as a stand-in body for tests, benchmarks and previews: 120 × 118 gives about 14k vertices
/// and 28k triangles, the size of a MakeHuman body.
pub fn ellipsoid_mesh(
    center: Vec3,
    radii: Vec3,
    segments: u32,
    rings: u32,
) -> (Vec<Vec3>, Vec<u32>) {
    let (segments, rings) = (segments.max(3), rings.max(2));
    let mut positions = Vec::with_capacity(((rings + 1) * segments) as usize);
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segments {
            let phi = std::f32::consts::TAU * s as f32 / segments as f32;
            // Exact poles, so that their degenerate triangles have zero area.
            let (sin, cos) = match r {
                0 => (0.0, 1.0),
                _ if r == rings => (0.0, -1.0),
                _ => theta.sin_cos(),
            };
            let dir = Vec3::new(sin * phi.cos(), -cos, sin * phi.sin());
            positions.push(center + dir * radii);
        }
    }
    let mut indices = Vec::with_capacity((rings * segments * 6) as usize);
    for r in 0..rings {
        for s in 0..segments {
            let a = r * segments + s;
            let b = r * segments + (s + 1) % segments;
            let (c, d) = (a + segments, b + segments);
            indices.extend_from_slice(&[a, c, b, b, c, d]);
        }
    }
    (positions, indices)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Applies the clip-space forms to a camera point and returns OpenCV pixel coordinates.
    fn to_pixel(k: &Intrinsics, p: Vec3) -> (f64, f64, f64) {
        let c = clip_coefficients(k, 0.05, 50.0);
        let (x, y, z) = (f64::from(p.x), f64::from(p.y), f64::from(p.z));
        let (xc, yc, zc, w) = (c[0] * x + c[1] * z, c[2] * y + c[3] * z, c[4] * z + c[5], z);
        let (xn, yn) = (xc / w, yc / w);
        let u = (xn + 1.0) / 2.0 * f64::from(k.width) - 0.5;
        let v = (1.0 - yn) / 2.0 * f64::from(k.height) - 0.5;
        (u, v, zc / w)
    }

    #[test]
    fn clip_forms_match_pinhole_projection() {
        let k = Intrinsics {
            width: 640,
            height: 480,
            fx: 500.0,
            fy: 520.0,
            cx: 300.25,
            cy: 250.5,
        };
        for p in [
            Vec3::new(0.3, -0.2, 2.0),
            Vec3::new(-1.0, 0.7, 5.5),
            Vec3::ZERO.with_z(1.0),
        ] {
            let [u, v] = k.project(p);
            let (pu, pv, _) = to_pixel(&k, p);
            assert!((pu - f64::from(u)).abs() < 1e-4, "u {pu} vs {u}");
            assert!((pv - f64::from(v)).abs() < 1e-4, "v {pv} vs {v}");
        }
    }

    #[test]
    fn reversed_depth_maps_near_to_one_and_far_to_zero() {
        let k = Intrinsics::kinect_v2();
        assert!((to_pixel(&k, Vec3::new(0.0, 0.0, 0.05)).2 - 1.0).abs() < 1e-9);
        assert!(to_pixel(&k, Vec3::new(0.0, 0.0, 50.0)).2.abs() < 1e-9);
        let mid = to_pixel(&k, Vec3::new(0.0, 0.0, 3.0)).2;
        let farther = to_pixel(&k, Vec3::new(0.0, 0.0, 3.001)).2;
        assert!(mid > farther && farther > 0.0);
    }

    #[test]
    fn padded_rows_are_copy_aligned() {
        assert_eq!(padded_row(512, 4), 2048);
        assert_eq!(padded_row(512, 1), 512);
        assert_eq!(padded_row(100, 1), 256);
        assert_eq!(padded_row(65, 4), 512);
    }

    #[test]
    fn unpad_strips_row_padding() {
        let src = [1, 2, 3, 0, 4, 5, 6, 0];
        let mut dst = [0u8; 6];
        unpad(&src, 4, &mut dst, 3);
        assert_eq!(dst, [1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn ellipsoid_has_body_size_and_valid_indices() {
        let (p, i) = ellipsoid_mesh(Vec3::new(0.0, 0.0, 2.0), Vec3::new(0.3, 0.9, 0.2), 120, 118);
        assert_eq!(p.len(), 119 * 120);
        assert_eq!(i.len() / 3, 120 * 118 * 2);
        assert!(i.iter().all(|&x| (x as usize) < p.len()));
        let top = p.iter().map(|v| v.y).fold(f32::INFINITY, f32::min);
        assert!((top + 0.9).abs() < 1e-6, "top {top}");
    }
}
