//! The wgpu path tracer: WGSL in `shaders/` (mapping, sampling, GGX, the environment light,
//! the scene; one compute pass adds samples to an rgba32float accumulation), the same scene
//! JSON, strategies, conventions and `max_depth` meaning as the CPU tracer ([`crate::trace`]).
//! The integer codes the shaders switch on are generated from the Rust enums ([`codes`]); the
//! uniform and storage structs are laid out in [`types`] with their sizes asserted.
//!
//! Every WGSL function with a Rust twin names it in a `Mirror:` comment and the twin names the
//! WGSL back; `tests/gpu.rs` compares them on fixed inputs ([`parity`]) and compares whole
//! renders against the CPU tracer region by region. The light table the GPU samples may be
//! coarser than the map ([`crate::gpu::light`]); its pdf is the pdf of what is sampled.
//!
//! Headless: [`Context::new`] asks for any adapter (a discrete GPU first, then integrated,
//! then software such as Mesa's lavapipe) and fails with a message naming what was tried.

pub mod bake;
pub mod codes;
pub mod light;
pub mod parity;
pub mod tracer;
pub mod types;

use std::fmt;

/// WGSL of the shared library (`shaders/common.wgsl`).
pub const COMMON_WGSL: &str = include_str!("../../shaders/common.wgsl");
/// WGSL of the path-tracing pass.
pub const TRACE_WGSL: &str = include_str!("../../shaders/trace.wgsl");
/// WGSL of the formula-parity pass.
pub const PARITY_WGSL: &str = include_str!("../../shaders/parity.wgsl");
/// WGSL of the split-sum shading pass.
pub const SPLIT_SUM_WGSL: &str = include_str!("../../shaders/split_sum.wgsl");
/// WGSL of the bake passes (mip 0, glossy levels, irradiance, BRDF LUT).
pub const BAKE_WGSL: &str = include_str!("../../shaders/bake.wgsl");
/// WGSL of the display (tone-map) pass.
pub const TONEMAP_WGSL: &str = include_str!("../../shaders/tonemap.wgsl");

/// A complete module: the generated codes ([`codes::wgsl_constants`]), the library and an
/// entry-point file.
pub fn module_source(entry: &str) -> String {
    format!("{}\n{COMMON_WGSL}\n{entry}", codes::wgsl_constants())
}

/// A module that does without the library (the display pass): the generated codes and the file.
pub fn standalone_source(file: &str) -> String {
    format!("{}\n{file}", codes::wgsl_constants())
}

/// Every shader module the crate builds, by name (for validation and for the pipelines).
pub fn all_modules() -> Vec<(&'static str, String)> {
    vec![
        ("trace", module_source(TRACE_WGSL)),
        ("parity", module_source(PARITY_WGSL)),
        ("split_sum", module_source(SPLIT_SUM_WGSL)),
        ("bake", module_source(BAKE_WGSL)),
        ("tonemap", standalone_source(TONEMAP_WGSL)),
    ]
}

/// Why no GPU could be used.
#[derive(Clone, Debug)]
pub struct GpuUnavailable(pub String);

impl fmt::Display for GpuUnavailable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "no usable GPU adapter: {}", self.0)
    }
}

impl std::error::Error for GpuUnavailable {}

/// Why the GPU tracer could not do what was asked.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("the {width}x{height} map exceeds the device's {max} texture limit and cannot be halved evenly")]
    MapTooLarge { width: usize, height: usize, max: usize },
    #[error("image size {width}x{height} differs from the tracer's {tracer_width}x{tracer_height}")]
    SizeChanged { width: u32, height: u32, tracer_width: u32, tracer_height: u32 },
    #[error(transparent)]
    Products(#[from] crate::error::MissingProduct),
    #[error("no split-sum products uploaded")]
    NoSplitSum,
    #[error("tone map {0} is drawn on the CPU")]
    CpuToneMap(&'static str),
    #[error("the device cannot build the {name} pipeline: {message}")]
    Pipeline { name: String, message: String },
    #[error("the GPU tracer draws from one independent stream per pixel; the {0} sampler runs on the CPU tracer (--device cpu)")]
    Sampler(&'static str),
}

/// A device and queue with the adapter's description.
pub struct Context {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
}

impl Context {
    /// Open the best adapter without a window.
    pub fn new() -> Result<Context, GpuUnavailable> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| {
            GpuUnavailable(format!(
                "{e} (on Linux without a GPU install Mesa's lavapipe: apt install mesa-vulkan-drivers libvulkan1)"
            ))
        })?;
        Self::from_adapter(&adapter)
    }

    /// Open a device on `adapter` with the adapter's own limits (large maps need them).
    pub fn from_adapter(adapter: &wgpu::Adapter) -> Result<Context, GpuUnavailable> {
        let adapter_info = adapter.get_info();
        let supported = adapter.limits();
        let limits = wgpu::Limits {
            max_texture_dimension_2d: supported.max_texture_dimension_2d,
            max_storage_buffer_binding_size: supported.max_storage_buffer_binding_size,
            max_buffer_size: supported.max_buffer_size,
            ..wgpu::Limits::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("envscope"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuUnavailable(format!("{} ({:?}): {e}", adapter_info.name, adapter_info.backend)))?;
        Ok(Context { device, queue, adapter_info, limits })
    }

    /// "name (backend, device type)".
    pub fn describe(&self) -> String {
        format!("{} ({:?}, {:?})", self.adapter_info.name, self.adapter_info.backend, self.adapter_info.device_type)
    }

    /// Block until the queue is idle.
    pub fn wait(&self) {
        let _ = self.device.poll(wgpu::PollType::Wait { submission_index: None, timeout: None });
    }

    /// Read mip 0 of a 2D texture back as tightly packed rows (`bytes_per_texel` per texel).
    pub fn read_texture(&self, texture: &wgpu::Texture, bytes_per_texel: u32) -> Vec<u8> {
        let (width, height) = (texture.width(), texture.height());
        let row_bytes = width * bytes_per_texel;
        // Copies to buffers need rows padded to 256 bytes.
        let padded = row_bytes.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded * height) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&Default::default());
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
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        );
        self.queue.submit([encoder.finish()]);
        let bytes = self.read_buffer(&buffer);
        let mut out = Vec::with_capacity((row_bytes * height) as usize);
        for row in bytes.chunks_exact(padded as usize).take(height as usize) {
            out.extend_from_slice(&row[..row_bytes as usize]);
        }
        out
    }

    /// Read a buffer created with `MAP_READ`.
    pub fn read_buffer(&self, buffer: &wgpu::Buffer) -> Vec<u8> {
        let slice = buffer.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait();
        rx.recv().expect("map callback").expect("buffer maps");
        let data = slice.get_mapped_range().expect("mapped range").to_vec();
        buffer.unmap();
        data
    }
}
