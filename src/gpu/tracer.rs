//! The GPU path tracer: scene upload, the light table, progressive accumulation (ping-pong
//! rgba32float textures: rgb = radiance sum, a = samples), read-back and the display pass.

use super::codes;
use super::types::{GpuDisplay, GpuMaterial, GpuParams, GpuSphere, GpuSun};
use super::{Context, GpuError};
use crate::gpu::light::{GpuLightTable, LightKind};
use crate::image::HdrImage;
use crate::mapping::{resample, Layout};
use crate::sampling::Strategy;
use crate::scene::Scene;
use crate::tonemap::ToneMap;
use crate::trace::env::{EnvFilter, EnvLight};
use crate::trace::geometry::Geometry;
use crate::trace::material::Bsdf;
use crate::trace::render::{light_plan, Camera, PlanNote, Render, TraceOptions};
use crate::trace::split_sum::SplitSum;
use crate::trace::sun::SunLights;
use std::sync::Arc;
use std::time::Instant;
use wgpu::util::DeviceExt;

/// Samples per pixel in one dispatch of [`GpuTracer::render`].
pub const SAMPLES_PER_PASS: u32 = 8;

fn storage<T: bytemuck::Pod>(ctx: &Context, label: &str, data: &[T]) -> wgpu::Buffer {
    ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::cast_slice(data),
        usage: wgpu::BufferUsages::STORAGE,
    })
}

fn rgba32_texture(ctx: &Context, label: &str, img: &HdrImage, mips: &[&HdrImage]) -> wgpu::Texture {
    let levels: Vec<&HdrImage> = std::iter::once(img).chain(mips.iter().copied()).collect();
    let tex = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width: img.width() as u32, height: img.height() as u32, depth_or_array_layers: 1 },
        mip_level_count: levels.len() as u32,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba32Float,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    for (m, level) in levels.iter().enumerate() {
        let data: Vec<f32> = level.pixels().iter().flat_map(|p| [p[0], p[1], p[2], 1.0]).collect();
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &tex,
                mip_level: m as u32,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            bytemuck::cast_slice(&data),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(level.width() as u32 * 16),
                rows_per_image: Some(level.height() as u32),
            },
            wgpu::Extent3d { width: level.width() as u32, height: level.height() as u32, depth_or_array_layers: 1 },
        );
    }
    tex
}

fn layout_entry(binding: u32, ty: wgpu::BindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry { binding, visibility: wgpu::ShaderStages::COMPUTE, ty, count: None }
}

fn storage_ro() -> wgpu::BindingType {
    wgpu::BindingType::Buffer {
        ty: wgpu::BufferBindingType::Storage { read_only: true },
        has_dynamic_offset: false,
        min_binding_size: None,
    }
}

fn uniform() -> wgpu::BindingType {
    wgpu::BindingType::Buffer {
        ty: wgpu::BufferBindingType::Uniform,
        has_dynamic_offset: false,
        min_binding_size: None,
    }
}

fn float_texture() -> wgpu::BindingType {
    wgpu::BindingType::Texture {
        sample_type: wgpu::TextureSampleType::Float { filterable: false },
        view_dimension: wgpu::TextureViewDimension::D2,
        multisampled: false,
    }
}

fn storage_texture_write() -> wgpu::BindingType {
    wgpu::BindingType::StorageTexture {
        access: wgpu::StorageTextureAccess::WriteOnly,
        format: wgpu::TextureFormat::Rgba32Float,
        view_dimension: wgpu::TextureViewDimension::D2,
    }
}

/// Split-sum products on the GPU.
struct SplitSumGpu {
    group: [wgpu::BindGroup; 2],
}

/// A scene prepared on the GPU with one strategy.
pub struct GpuTracer {
    ctx: Arc<Context>,
    width: u32,
    height: u32,
    params: GpuParams,
    params_buffer: wgpu::Buffer,
    scene_group: wgpu::BindGroup,
    pub(crate) scene_layout: wgpu::BindGroupLayout,
    accum: [wgpu::Texture; 2],
    accum_groups: [wgpu::BindGroup; 2],
    trace_pipeline: wgpu::ComputePipeline,
    split_layout: wgpu::BindGroupLayout,
    split_pipeline: wgpu::ComputePipeline,
    split: Option<SplitSumGpu>,
    /// Index of the texture holding the latest accumulation.
    current: usize,
    samples: u32,
    seed: u32,
    notes: Vec<PlanNote>,
    bsdfs: Vec<Bsdf>,
    owners: Vec<String>,
}

/// The map as the device can hold it: halved (power-preserving) until it fits the device's
/// texture limit, with a note when it was.
fn device_map(ctx: &Context, light: &EnvLight) -> Result<(HdrImage, Option<PlanNote>), GpuError> {
    let max_dim = ctx.limits.max_texture_dimension_2d as usize;
    let full = light.image();
    let mut map = full.clone().into_owned();
    while (map.width() > max_dim || map.height() > max_dim) && map.width() % 2 == 0 && map.height() % 2 == 0 {
        map = resample::halve(&map, Layout::Equirect);
    }
    if map.width() > max_dim || map.height() > max_dim {
        return Err(GpuError::MapTooLarge { width: full.width(), height: full.height(), max: max_dim });
    }
    let note = (map.width() != full.width()).then(|| PlanNote {
        component: "GPU environment texture".into(),
        used: true,
        reason: format!(
            "{}x{}, halved from {}x{} to fit the device's {max_dim} texture limit",
            map.width(),
            map.height(),
            full.width(),
            full.height()
        ),
    });
    Ok((map, note))
}

/// The light table for the strategy's sampler (`wanted`; None: the scene samples no light).
fn light_table(wanted: Option<Strategy>, light: &EnvLight, map: &HdrImage, filter: EnvFilter) -> GpuLightTable {
    match wanted {
        None => GpuLightTable::trivial(LightKind::None, "the strategy or scene samples no light".into()),
        Some(_) if light.black => {
            GpuLightTable::trivial(LightKind::None, "the map is black: there is no light to sample".into())
        }
        Some(strategy) => {
            let luminance = HdrImage::from_fn(map.width(), map.height(), |x, y| {
                let l = crate::luminance(map.get(x, y));
                [l, l, l]
            });
            match filter {
                EnvFilter::Bilinear => GpuLightTable::build_bilinear(&luminance, strategy),
                EnvFilter::Nearest => GpuLightTable::build(&luminance, strategy),
            }
        }
    }
}

/// The suns' part of [`GpuParams`] (the scene holds at most `MAX_LIGHTS`).
fn set_sun_params(params: &mut GpuParams, suns: &SunLights) {
    params.sun_info = [suns.suns.len().min(params.suns.len()) as u32, 0, 0, 0];
    for (g, s) in params.suns.iter_mut().zip(&suns.suns) {
        *g = GpuSun {
            dir_cos: [s.dir.x, s.dir.y, s.dir.z, s.cos_max],
            radiance_pdf: [s.radiance.x, s.radiance.y, s.radiance.z, s.pdf()],
            one_minus_cos: [s.one_minus_cos, 0.0, 0.0, 0.0],
        };
    }
}

/// The camera's part of [`GpuParams`].
fn set_camera_params(params: &mut GpuParams, c: &Camera) {
    params.origin_half_x = [c.origin.x, c.origin.y, c.origin.z, c.half_x];
    params.forward_half_y = [c.forward.x, c.forward.y, c.forward.z, c.half_y];
    params.right_width = [c.right.x, c.right.y, c.right.z, c.width];
    params.up_height = [c.up.x, c.up.y, c.up.z, c.height];
}

fn scene_params(
    scene: &Scene,
    geometry: &Geometry,
    options: TraceOptions,
    map: &HdrImage,
    table: &GpuLightTable,
) -> GpuParams {
    let (sin_r, cos_r) = scene.env.rotation_y_deg.to_radians().sin_cos();
    let disk = geometry.disk();
    let mut params = GpuParams {
        env: [cos_r, sin_r, scene.env.scale, if scene.env.hide { 1.0 } else { 0.0 }],
        counts: [
            geometry.spheres().len() as u32,
            disk.is_some() as u32,
            scene.max_depth,
            codes::strategy(options.strategy),
        ],
        dims: [map.width() as u32, map.height() as u32, table.width, table.height],
        frame: [0, 0, 0, codes::light_kind(table.kind)],
        disk: disk.map_or([0.0; 4], |d| [d.center.x, d.center.y, d.center.z, d.radius2]),
        flags: [
            disk.map_or(0, |d| d.material as u32),
            codes::env_filter(options.env_filter),
            codes::masking(options.masking),
            0,
        ],
        ..Default::default()
    };
    set_camera_params(&mut params, &Camera::from_scene(scene));
    params
}

/// Spheres and materials as the WGSL reads them (one default entry when there are none, so
/// every binding has data).
fn scene_records(geometry: &Geometry, bsdfs: &[Bsdf]) -> (Vec<GpuSphere>, Vec<GpuMaterial>) {
    let mut spheres: Vec<GpuSphere> = geometry
        .spheres()
        .iter()
        .map(|s| GpuSphere {
            center_radius: [s.center.x, s.center.y, s.center.z, s.radius],
            material: [s.material as u32, 0, 0, 0],
        })
        .collect();
    if spheres.is_empty() {
        spheres.push(GpuSphere::default());
    }
    let mut materials: Vec<GpuMaterial> = bsdfs
        .iter()
        .map(|b| {
            let kind = [codes::material_kind(b), 0, 0, 0];
            match *b {
                Bsdf::Diffuse { albedo } => {
                    GpuMaterial { color: [albedo.x, albedo.y, albedo.z, 0.0], params: [0.0; 4], kind }
                }
                Bsdf::Glossy { alpha, f0, .. } => {
                    GpuMaterial { color: [f0.x, f0.y, f0.z, 0.0], params: [alpha, 0.0, 0.0, 0.0], kind }
                }
                Bsdf::Mirror { f0 } => GpuMaterial { color: [f0.x, f0.y, f0.z, 0.0], params: [0.0; 4], kind },
            }
        })
        .collect();
    if materials.is_empty() {
        materials.push(GpuMaterial::default());
    }
    (spheres, materials)
}

/// Group 0 of every pass: the parameters, the scene, the map and the light table.
struct SceneBindings {
    params_buffer: wgpu::Buffer,
    layout: wgpu::BindGroupLayout,
    group: wgpu::BindGroup,
}

impl SceneBindings {
    fn new(
        ctx: &Context,
        params: &GpuParams,
        records: (Vec<GpuSphere>, Vec<GpuMaterial>),
        map: &HdrImage,
        table: &GpuLightTable,
    ) -> SceneBindings {
        let device = &ctx.device;
        let params_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(params),
            // Bound twice (see the scene bindings in shaders/common.wgsl): as a uniform for
            // the scene's constants and as storage for the camera and the frame.
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        });
        let spheres = storage(ctx, "spheres", &records.0);
        let materials = storage(ctx, "materials", &records.1);
        let rows_alias = storage(ctx, "light rows alias", &table.rows_alias);
        let bins = storage(ctx, "light bins", &table.bins);
        let rows = storage(ctx, "light rows", &table.rows);
        let env_view = rgba32_texture(ctx, "env", map, &[]).create_view(&Default::default());
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene"),
            entries: &[
                layout_entry(0, uniform()),
                layout_entry(1, storage_ro()),
                layout_entry(2, storage_ro()),
                layout_entry(3, float_texture()),
                layout_entry(4, storage_ro()),
                layout_entry(5, storage_ro()),
                layout_entry(6, storage_ro()),
                layout_entry(7, storage_ro()),
            ],
        });
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: params_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: spheres.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: materials.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&env_view) },
                wgpu::BindGroupEntry { binding: 4, resource: rows_alias.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 5, resource: bins.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 6, resource: rows.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 7, resource: params_buffer.as_entire_binding() },
            ],
        });
        SceneBindings { params_buffer, layout, group }
    }
}

/// The ping-pong accumulation textures and the bind groups that read one and write the other.
struct Accumulation {
    textures: [wgpu::Texture; 2],
    layout: wgpu::BindGroupLayout,
    groups: [wgpu::BindGroup; 2],
}

impl Accumulation {
    fn new(device: &wgpu::Device, width: u32, height: u32) -> Accumulation {
        let make = |label: &str| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba32Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING
                    | wgpu::TextureUsages::STORAGE_BINDING
                    | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            })
        };
        let textures = [make("accum 0"), make("accum 1")];
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("accum"),
            entries: &[layout_entry(0, float_texture()), layout_entry(1, storage_texture_write())],
        });
        let views: Vec<wgpu::TextureView> = textures.iter().map(|t| t.create_view(&Default::default())).collect();
        let group = |read: usize| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("accum"),
                layout: &layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&views[read]) },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&views[1 - read]) },
                ],
            })
        };
        let groups = [group(0), group(1)];
        Accumulation { textures, layout, groups }
    }
}

/// Group 1 of the split-sum pass: the accumulation pair, the sizes, and the three products.
fn split_sum_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("split-sum"),
        entries: &[
            layout_entry(0, float_texture()),
            layout_entry(1, storage_texture_write()),
            layout_entry(2, uniform()),
            layout_entry(3, float_texture()),
            layout_entry(4, float_texture()),
            layout_entry(5, float_texture()),
        ],
    })
}

/// A compute pipeline, or the device's own words for why it cannot build one (a driver whose
/// shader compiler rejects the translated WGSL, say) rather than the uncaptured-error panic.
pub(crate) fn compute_pipeline(
    device: &wgpu::Device,
    name: &str,
    source: String,
    entry: &str,
    groups: [&wgpu::BindGroupLayout; 2],
) -> Result<wgpu::ComputePipeline, GpuError> {
    compute_pipeline_with(device, name, source, entry, &[Some(groups[0]), Some(groups[1])])
}

/// [`compute_pipeline`] over any bind group layouts (None: a group the entry point leaves
/// empty).
pub(crate) fn compute_pipeline_with(
    device: &wgpu::Device,
    name: &str,
    source: String,
    entry: &str,
    groups: &[Option<&wgpu::BindGroupLayout>],
) -> Result<wgpu::ComputePipeline, GpuError> {
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(name),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(name),
        bind_group_layouts: groups,
        immediate_size: 0,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(name),
        layout: Some(&layout),
        module: &module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    });
    match pollster::block_on(scope.pop()) {
        None => Ok(pipeline),
        Some(e) => Err(GpuError::Pipeline { name: name.to_string(), message: first_lines(&e.to_string(), 6) }),
    }
}

/// The first `n` lines of a driver message (shader compilers list every overload they tried).
pub(crate) fn first_lines(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = lines.iter().take(n).copied().collect::<Vec<_>>().join(" / ");
    if lines.len() > n {
        out.push_str(&format!(" / ... ({} more lines)", lines.len() - n));
    }
    out
}

impl GpuTracer {
    /// Upload `scene` lit by the equirect `env` for `options`.
    pub fn new(ctx: Arc<Context>, scene: &Scene, env: &HdrImage, options: TraceOptions) -> Result<GpuTracer, GpuError> {
        if options.sampler != crate::trace::SamplerKind::Independent {
            return Err(GpuError::Sampler(options.sampler.name()));
        }
        let geometry = Geometry::from_scene(scene);
        let bsdfs: Vec<Bsdf> = geometry.materials.iter().map(|m| Bsdf::new(m, options.masking)).collect();
        let wanted = light_plan(scene, &bsdfs, options.strategy).ok();
        let light = EnvLight::new(env, scene.env.scale, scene.env.rotation_y_deg, options.env_filter, None);
        let (map, map_note) = device_map(&ctx, &light)?;
        let table = light_table(wanted, &light, &map, options.env_filter);
        let mut notes: Vec<PlanNote> = map_note.into_iter().chain(light.sanitize_note()).collect();
        notes.push(PlanNote {
            component: "GPU light table".into(),
            used: table.kind != LightKind::None,
            reason: format!("{} ({} bytes)", table.note, table.bytes()),
        });
        if options.caustics && options.strategy == crate::trace::LightStrategy::Mis {
            notes.push(PlanNote {
                component: "caustic light tracing".into(),
                used: false,
                reason: "the GPU tracer traces camera paths only (the CPU tracer light-traces caustics)".into(),
            });
        }
        let suns = SunLights::of_scene(scene);
        notes.push(crate::trace::render::sun_note(scene, &suns, &bsdfs, options.strategy));
        let mut params = scene_params(scene, &geometry, options, &map, &table);
        set_sun_params(&mut params, &suns);
        let bindings = SceneBindings::new(&ctx, &params, scene_records(&geometry, &bsdfs), &map, &table);
        let (width, height) = (scene.image.width, scene.image.height);
        let device = &ctx.device;
        let accum = Accumulation::new(device, width, height);
        let trace_pipeline = compute_pipeline(
            device,
            "trace",
            super::module_source(super::TRACE_WGSL),
            "trace_main",
            [&bindings.layout, &accum.layout],
        )?;
        let split_layout = split_sum_layout(device);
        let split_pipeline = compute_pipeline(
            device,
            "split-sum",
            super::module_source(super::SPLIT_SUM_WGSL),
            "split_sum_main",
            [&bindings.layout, &split_layout],
        )?;
        Ok(GpuTracer {
            ctx,
            width,
            height,
            params,
            params_buffer: bindings.params_buffer,
            scene_group: bindings.group,
            scene_layout: bindings.layout,
            accum: accum.textures,
            accum_groups: accum.groups,
            trace_pipeline,
            split_layout,
            split_pipeline,
            split: None,
            current: 0,
            samples: 0,
            seed: 1,
            notes,
            bsdfs,
            owners: geometry.owners.clone(),
        })
    }

    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    pub fn notes(&self) -> &[PlanNote] {
        &self.notes
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Samples per pixel accumulated since the last reset.
    pub fn samples(&self) -> u32 {
        self.samples
    }

    pub(crate) fn scene_group(&self) -> &wgpu::BindGroup {
        &self.scene_group
    }

    /// Move the camera to `scene`'s and start a new accumulation (the image size must stay).
    pub fn set_camera(&mut self, scene: &Scene) -> Result<(), GpuError> {
        if (scene.image.width, scene.image.height) != (self.width, self.height) {
            return Err(GpuError::SizeChanged {
                width: scene.image.width,
                height: scene.image.height,
                tracer_width: self.width,
                tracer_height: self.height,
            });
        }
        set_camera_params(&mut self.params, &Camera::from_scene(scene));
        self.samples = 0;
        Ok(())
    }

    /// Start a new accumulation with `seed`.
    pub fn reset(&mut self, seed: u64) {
        self.samples = 0;
        self.seed = (seed ^ (seed >> 32)) as u32;
    }

    fn dispatch(&mut self, k: u32, split: bool) {
        self.params.frame[0] = self.seed;
        self.params.frame[1] = self.samples;
        self.params.frame[2] = k;
        self.ctx.queue.write_buffer(&self.params_buffer, 0, bytemuck::bytes_of(&self.params));
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(if split { "split-sum" } else { "trace" }),
                timestamp_writes: None,
            });
            if split {
                let s = self.split.as_ref().expect("split-sum products uploaded");
                pass.set_pipeline(&self.split_pipeline);
                pass.set_bind_group(1, &s.group[self.current], &[]);
            } else {
                pass.set_pipeline(&self.trace_pipeline);
                pass.set_bind_group(1, &self.accum_groups[self.current], &[]);
            }
            pass.set_bind_group(0, &self.scene_group, &[]);
            pass.dispatch_workgroups(self.width.div_ceil(8), self.height.div_ceil(8), 1);
        }
        self.ctx.queue.submit([encoder.finish()]);
        self.current = 1 - self.current;
        self.samples += k;
    }

    /// Add `k` path-traced samples per pixel (one dispatch).
    pub fn add_samples(&mut self, k: u32) {
        self.dispatch(k.max(1), false);
    }

    /// The latest accumulation (rgb sum, a = samples), for display.
    pub fn accumulation(&self) -> &wgpu::Texture {
        &self.accum[self.current]
    }

    /// Read the accumulation back as the per-pixel mean.
    pub fn read_image(&self) -> HdrImage {
        let raw = self.read_accumulation();
        let pixels = raw
            .chunks_exact(4)
            .map(|p| if p[3] > 0.0 { [p[0] / p[3], p[1] / p[3], p[2] / p[3]] } else { [0.0; 3] })
            .collect();
        HdrImage::from_pixels(self.width as usize, self.height as usize, pixels).expect("sized")
    }

    fn read_accumulation(&self) -> Vec<f32> {
        let bytes = self.ctx.read_texture(&self.accum[self.current], 16);
        bytemuck::pod_collect_to_vec::<u8, f32>(&bytes)
    }

    fn render_mode(&mut self, spp: u32, seed: u64, split: bool) -> Render {
        let spp = spp.max(1);
        self.reset(seed);
        let t0 = Instant::now();
        let mut left = spp;
        while left > 0 && !crate::progress::interrupted() {
            let k = left.min(SAMPLES_PER_PASS);
            self.dispatch(k, split);
            left -= k;
            if self.samples % (16 * SAMPLES_PER_PASS) == 0 {
                // Bound the work queued ahead, so an interrupt is answered within a few passes.
                self.ctx.wait();
            }
        }
        self.ctx.wait();
        let seconds = t0.elapsed().as_secs_f64();
        let image = self.read_image();
        Render {
            image,
            spp,
            seconds,
            samples_per_second: (self.width * self.height) as f64 * spp as f64 / seconds.max(1e-9),
            non_finite_samples: 0,
            samples_per_pixel: None,
            light_paths: 0,
        }
    }

    /// Path-trace `spp` samples per pixel from scratch. `seconds` covers the dispatches up to
    /// GPU completion, not the read-back. Non-finite samples are dropped as on the CPU but not
    /// counted (`non_finite_samples` is 0).
    pub fn render(&mut self, spp: u32, seed: u64) -> Render {
        self.render_mode(spp, seed, false)
    }

    /// Upload split-sum products (checked against the scene's materials).
    pub fn set_split_sum(&mut self, products: &SplitSum) -> Result<(), GpuError> {
        products.covers(&self.bsdfs, &self.owners)?;
        let ctx = self.ctx.clone();
        let size0 = products.specular.iter().flatten().next().map_or(1, |s| s.height());
        // Skipped levels upload as zeros (the coverage check proved the scene never reads them).
        let levels: Vec<HdrImage> = (0..products.specular.len().max(1))
            .map(|m| {
                let n = (size0 >> m).max(1);
                products
                    .specular
                    .get(m)
                    .and_then(|l| l.clone())
                    .filter(|l| l.height() == n)
                    .unwrap_or_else(|| HdrImage::new(6 * n, n))
            })
            .collect();
        let level_refs: Vec<&HdrImage> = levels[1..].iter().collect();
        let spec = rgba32_texture(&ctx, "specular", &levels[0], &level_refs);
        let irr_img = products.irradiance.clone().unwrap_or_else(|| HdrImage::new(6, 1));
        let irr = rgba32_texture(&ctx, "irradiance", &irr_img, &[]);
        let lut_img =
            products.lut.as_ref().map(|l| l.image.clone()).unwrap_or_else(|| HdrImage::filled(1, 1, [1.0, 0.0, 1.0]));
        let lut = rgba32_texture(&ctx, "lut", &lut_img, &[]);
        let sizes = [levels.len() as u32, size0 as u32, irr_img.height() as u32, lut_img.width() as u32];
        let sizes_buffer = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("split sizes"),
            contents: bytemuck::cast_slice(&sizes),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let views: Vec<wgpu::TextureView> = self.accum.iter().map(|t| t.create_view(&Default::default())).collect();
        let (sv, iv, lv) = (
            spec.create_view(&Default::default()),
            irr.create_view(&Default::default()),
            lut.create_view(&Default::default()),
        );
        let group = |read: usize| {
            ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("split-sum"),
                layout: &self.split_layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&views[read]) },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&views[1 - read]) },
                    wgpu::BindGroupEntry { binding: 2, resource: sizes_buffer.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&sv) },
                    wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::TextureView(&iv) },
                    wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::TextureView(&lv) },
                ],
            })
        };
        self.split = Some(SplitSumGpu { group: [group(0), group(1)] });
        Ok(())
    }

    /// Shade with the uploaded split-sum products at `spp` (jittered like the tracer).
    pub fn render_split_sum(&mut self, spp: u32, seed: u64) -> Result<Render, GpuError> {
        if self.split.is_none() {
            return Err(GpuError::NoSplitSum);
        }
        Ok(self.render_mode(spp, seed, true))
    }

    /// The display pass: the latest accumulation through exposure and a tone map, as 8-bit
    /// RGBA rows (the same formulas as the CPU's tone maps; see shaders/tonemap.wgsl).
    pub fn display_rgba8(&self, exposure_ev: f32, tonemap: ToneMap) -> Result<Vec<u8>, GpuError> {
        let Some(tm) = codes::tonemap(tonemap) else {
            return Err(GpuError::CpuToneMap(tonemap.name()));
        };
        let device = &self.ctx.device;
        let display = GpuDisplay { params: [exposure_ev.exp2(), 0.0, tm as f32, 0.0] };
        let ubuf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("display"),
            contents: bytemuck::bytes_of(&display),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let (layout, pipeline) = display_pipeline(device, DISPLAY_FORMAT);
        let view = self.accum[self.current].create_view(&Default::default());
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("display"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: ubuf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&view) },
            ],
        });
        let target = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("display target"),
            size: wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DISPLAY_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let target_view = target.create_view(&Default::default());
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("display"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.draw(0..3, 0..1);
        }
        self.ctx.queue.submit([encoder.finish()]);
        Ok(self.ctx.read_texture(&target, 4))
    }
}

/// The display pass's target format.
const DISPLAY_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// The display pass (one full-screen triangle through shaders/tonemap.wgsl) and its bind group
/// layout (the display uniform and the accumulation).
fn display_pipeline(
    device: &wgpu::Device,
    format: wgpu::TextureFormat,
) -> (wgpu::BindGroupLayout, wgpu::RenderPipeline) {
    let fragment_entry =
        |binding, ty| wgpu::BindGroupLayoutEntry { binding, visibility: wgpu::ShaderStages::FRAGMENT, ty, count: None };
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("display"),
        entries: &[fragment_entry(0, uniform()), fragment_entry(1, float_texture())],
    });
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("tonemap"),
        source: wgpu::ShaderSource::Wgsl(super::standalone_source(super::TONEMAP_WGSL).into()),
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("display"),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("display"),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(format.into())],
        }),
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        multiview_mask: None,
        cache: None,
    });
    (layout, pipeline)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A shader the device rejects is an error naming the pipeline, not the uncaptured-error
    /// panic (which would take the app down on a driver whose compiler refuses our WGSL).
    #[test]
    fn a_rejected_shader_is_an_error_not_a_panic() {
        let ctx = match Context::new() {
            Ok(c) => c,
            Err(e) if std::env::var_os("ENVSCOPE_REQUIRE_GPU").is_none() => {
                eprintln!("skipped: {e}");
                return;
            }
            Err(e) => panic!("ENVSCOPE_REQUIRE_GPU is set: {e}"),
        };
        let layout = split_sum_layout(&ctx.device);
        let broken = "@compute @workgroup_size(1) fn main() { let x: f32 = undefined_thing; }".to_string();
        match compute_pipeline(&ctx.device, "broken", broken, "main", [&layout, &layout]) {
            Err(GpuError::Pipeline { name, message }) => {
                assert_eq!(name, "broken");
                assert!(message.contains("undefined_thing"), "{message}");
            }
            Err(e) => panic!("another error: {e}"),
            Ok(_) => panic!("a broken shader built"),
        }
    }
}
