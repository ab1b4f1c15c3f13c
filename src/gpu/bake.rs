//! The bake's heavy passes as wgpu compute (`shaders/bake.wgsl`), behind
//! [`crate::bake::device::BakeDevice`]: the CPU plans the bake, splits the source and prepares
//! each level's texel sets exactly as for its own passes; the GPU sums them.
//!
//! - **mip 0**: a gather of `k x k` sub-points per cube texel (each weighted by its solid
//!   angle) of the source's rest (each texel less its hot excess) from an equirect or
//!   cube-strip source; the few hot texels (at most 1/96 of them) are splatted on the CPU
//!   with their exact power ([`resample::splat_sparse_to_cube_strip`]) and added. The source
//!   goes up in bands of rows when it is larger than one storage binding (a 16K map on a
//!   device with a 128 MiB binding limit). Other layouts are splatted on the CPU whole.
//! - **glossy levels**: the level's hot set plus its rest, as one set or as near-far cells
//!   (one workgroup per 16 x 16 tile of outputs, the tiles the CPU gathers for). Where the CPU
//!   would sample a level (past 2e9 texel pairs), the GPU sums it near-far instead: exact, and
//!   affordable on a GPU.
//! - **irradiance cube**: the cosine sum over the reduced source.
//! - **BRDF LUT**: the same Hammersley points as the CPU, in f32.
//!
//! Sums run in f32 blocks of 256 terms added into a second f32 sum (the CPU adds its blocks into
//! f64): the two agree to about 1e-5 relative (tested on lavapipe, `tests/gpu.rs`).
//! Work is submitted in chunks of at most [`PAIRS_PER_SUBMIT`] texel pairs so that no single
//! submission runs long enough for a driver watchdog.

use super::tracer::{compute_pipeline_with, first_lines};
use super::Context;
use crate::bake::device::{cpu_mip0, BakeDevice, DeviceError, Mip0};
use crate::bake::prefilter::{ChainSource, LevelFilter, PrefilterSource, RestMethod, RestSets};
use crate::bake::texels::TexelSet;
use crate::brdf::ggx::Masking;
use crate::image::HdrImage;
use crate::mapping::{resample, Layout};
use std::sync::Arc;
use wgpu::util::DeviceExt;

/// Texel pairs (outputs x texels summed) one submission may hold.
pub const PAIRS_PER_SUBMIT: u64 = 1 << 32;
/// Outputs per tile side (`TILE` in shaders/bake.wgsl and in bake::prefilter).
const TILE: usize = 16;
/// Largest number of mip-0 sub-points per cube texel side.
const MAX_SUBPOINTS: u32 = 32;

/// The uniform block of `shaders/bake.wgsl` (`struct BakeParams`; fields documented there).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct BakeParams {
    sizes: [u32; 4],
    ranges: [u32; 4],
    more: [u32; 4],
    values: [f32; 4],
}

const _: () = assert!(std::mem::size_of::<BakeParams>() == 64);

struct Pass {
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::ComputePipeline,
}

/// The bake's passes on one device.
pub struct GpuBaker {
    ctx: Arc<Context>,
    mip0: Pass,
    level: Pass,
    lut: Pass,
    /// Largest band of source rows mip 0 uploads at once (None: the device's binding limit).
    band_bytes: Option<u64>,
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn uniform_entry() -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl GpuBaker {
    /// Build the three pipelines on `ctx`.
    pub fn new(ctx: Arc<Context>) -> Result<GpuBaker, super::GpuError> {
        let source = super::module_source(super::BAKE_WGSL);
        let pass = |name: &str, entry: &str, bindings: &[(u32, bool)]| {
            let mut entries = vec![uniform_entry()];
            entries.extend(bindings.iter().map(|&(b, ro)| storage_entry(b, ro)));
            let layout = ctx
                .device
                .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(name), entries: &entries });
            let pipeline = compute_pipeline_with(&ctx.device, name, source.clone(), entry, &[None, Some(&layout)])?;
            Ok::<Pass, super::GpuError>(Pass { layout, pipeline })
        };
        let mip0 = pass("bake mip0", "bake_mip0_main", &[(1, true), (2, false)])?;
        let level = pass("bake level", "bake_level_main", &[(3, true), (4, true), (5, true), (6, true), (7, false)])?;
        let lut = pass("bake lut", "bake_lut_main", &[(8, false)])?;
        Ok(GpuBaker { ctx, mip0, level, lut, band_bytes: None })
    }

    /// Open the best adapter and build the pipelines.
    pub fn open() -> Result<GpuBaker, String> {
        let ctx = Context::new().map_err(|e| e.to_string())?;
        GpuBaker::new(Arc::new(ctx)).map_err(|e| e.to_string())
    }

    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// Upload mip 0's source in bands of at most `bytes` (at least one row), as for a source
    /// over the device's binding limit.
    pub fn with_band_bytes(mut self, bytes: u64) -> GpuBaker {
        self.band_bytes = Some(bytes);
        self
    }

    fn error(&self, message: impl Into<String>) -> DeviceError {
        DeviceError { device: self.describe(), message: message.into() }
    }

    /// The storage binding limit in bytes.
    fn binding_limit(&self) -> u64 {
        self.ctx.limits.max_storage_buffer_binding_size.min(self.ctx.limits.max_buffer_size)
    }

    /// A read-only storage buffer of `data` (at least 16 bytes: empty bindings are invalid).
    fn input(&self, label: &str, data: &[u8]) -> Result<wgpu::Buffer, DeviceError> {
        if data.len() as u64 > self.binding_limit() {
            return Err(self.error(format!(
                "{label} needs {:.0} MiB, over the device's {:.0} MiB storage binding limit",
                data.len() as f64 / 1048576.0,
                self.binding_limit() as f64 / 1048576.0
            )));
        }
        let padded;
        let contents = if data.len() < 16 {
            padded = [data, &[0u8; 16][..16 - data.len()]].concat();
            &padded[..]
        } else {
            data
        };
        Ok(self.ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE,
        }))
    }

    /// A writable storage buffer of `bytes` that can be read back (and written from the CPU).
    fn output(&self, label: &str, bytes: u64) -> Result<wgpu::Buffer, DeviceError> {
        if bytes > self.binding_limit() {
            return Err(self.error(format!(
                "{label} needs {:.0} MiB, over the device's {:.0} MiB storage binding limit",
                bytes as f64 / 1048576.0,
                self.binding_limit() as f64 / 1048576.0
            )));
        }
        Ok(self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(16),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }))
    }

    fn uniform(&self, params: &BakeParams) -> wgpu::Buffer {
        self.ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("bake params"),
            contents: bytemuck::bytes_of(params),
            usage: wgpu::BufferUsages::UNIFORM,
        })
    }

    fn group(&self, pass: &Pass, params: &wgpu::Buffer, buffers: &[(u32, &wgpu::Buffer)]) -> wgpu::BindGroup {
        let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() }];
        entries.extend(
            buffers.iter().map(|&(binding, b)| wgpu::BindGroupEntry { binding, resource: b.as_entire_binding() }),
        );
        self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pass.layout,
            entries: &entries,
        })
    }

    /// Run one dispatch of `pass` and wait for it.
    fn dispatch(&self, pass: &Pass, group: &wgpu::BindGroup, groups: (u32, u32)) {
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        {
            let mut cp = encoder.begin_compute_pass(&Default::default());
            cp.set_pipeline(&pass.pipeline);
            cp.set_bind_group(1, group, &[]);
            cp.dispatch_workgroups(groups.0.max(1), groups.1.max(1), 1);
        }
        self.ctx.queue.submit([encoder.finish()]);
        self.ctx.wait();
    }

    /// Read `bytes` of `buffer` back.
    fn read(&self, buffer: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>, DeviceError> {
        let staging = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("bake readback"),
            size: bytes.max(16),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, bytes.max(16));
        self.ctx.queue.submit([encoder.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.ctx.wait();
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(self.error(format!("reading the results back failed: {e}"))),
            Err(_) => return Err(self.error("the device never answered the readback")),
        }
        let data = slice.get_mapped_range().map_err(|e| self.error(format!("readback: {e}")))?.to_vec();
        staging.unmap();
        Ok(data[..bytes as usize].to_vec())
    }

    /// Run `work` inside validation and out-of-memory error scopes: a device error becomes a
    /// [`DeviceError`] rather than wgpu's uncaptured-error panic.
    fn scoped<T>(&self, what: &str, work: impl FnOnce() -> Result<T, DeviceError>) -> Result<T, DeviceError> {
        let oom = self.ctx.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = work();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        match (v, o) {
            (Some(e), _) | (None, Some(e)) => Err(self.error(format!("{what}: {}", first_lines(&e.to_string(), 6)))),
            (None, None) => out,
        }
    }

    /// A `w x h` image from vec4 texels (rgb of each).
    fn image_of(bytes: &[u8], w: usize, h: usize, stride: usize, offset: usize) -> HdrImage {
        let v: &[[f32; 4]] = bytemuck::cast_slice(bytes);
        HdrImage::from_fn(w, h, |x, y| {
            let t = v[(y * w + x) * stride + offset];
            [t[0], t[1], t[2]]
        })
    }

    /// Sub-points per cube texel side for a `size` cube from a source `sh` texels high in
    /// `layout`: about three across each source texel the largest cube texel covers.
    fn subpoints(size: usize, sh: usize, layout: Layout) -> u32 {
        let cube_texel = 2.0 / size as f64; // the face centre texel's angle, radians
        let src_texel = match layout {
            Layout::Equirect => std::f64::consts::PI / sh as f64,
            _ => 2.0 / sh as f64,
        };
        ((3.0 * cube_texel / src_texel).ceil() as u32).clamp(2, MAX_SUBPOINTS)
    }
}

impl BakeDevice for GpuBaker {
    fn describe(&self) -> String {
        format!("gpu: {}", self.ctx.describe())
    }

    fn mip0(&self, src: &PrefilterSource, size: usize) -> Result<Mip0, DeviceError> {
        let (image, layout) = src.source();
        let gathered = matches!(layout, Layout::Equirect | Layout::CubeStrip);
        if src.constant().is_some() || !gathered {
            // Constant maps need no pass; the other layouts are splatted on the CPU.
            return Ok(cpu_mip0(src, size));
        }
        let size = size.max(1);
        let (w, h) = Layout::CubeStrip.dims_for_size(size);
        let (sw, sh) = (image.width(), image.height());
        let split = src.split();
        let threshold = if split.hot_texels > 0 { split.threshold } else { f32::MAX };
        let k = Self::subpoints(size, sh, layout);
        let row_bytes = (sw * 12) as u64;
        let band_bytes = self.band_bytes.unwrap_or(u64::MAX).min(self.binding_limit());
        let rows_per_band = ((band_bytes / row_bytes) as usize).clamp(1, sh);
        self.scoped("mip 0", || {
            let out_bytes = (w * h * 16) as u64;
            let out = self.output("mip 0", out_bytes)?;
            let mut first = 0;
            while first < sh {
                let last = (first + rows_per_band).min(sh);
                let rows: &[[f32; 3]] = &image.pixels()[first * sw..last * sw];
                let band = self.input("the source", bytemuck::cast_slice(rows))?;
                let params = self.uniform(&BakeParams {
                    sizes: [size as u32, sw as u32, sh as u32, k],
                    ranges: [(layout == Layout::CubeStrip) as u32, first as u32, last as u32, (first == 0) as u32],
                    more: [0; 4],
                    values: [threshold, 0.0, 0.0, 0.0],
                });
                let group = self.group(&self.mip0, &params, &[(1, &band), (2, &out)]);
                self.dispatch(&self.mip0, &group, ((w as u32).div_ceil(8), (h as u32).div_ceil(8)));
                first = last;
            }
            let bytes = self.read(&out, out_bytes)?;
            let v: &[[f32; 4]] = bytemuck::cast_slice(&bytes);
            let hot = (split.hot_texels > 0)
                .then(|| resample::splat_sparse_to_cube_strip(split.hot(0), layout, size).expect("a valid layout"));
            let mip0 = HdrImage::from_fn(w, h, |x, y| {
                let t = v[y * w + x];
                let rest = if t[3] > 0.0 { [t[0] / t[3], t[1] / t[3], t[2] / t[3]] } else { [0.0; 3] };
                match &hot {
                    Some(hot) => {
                        let c = hot.get(x, y);
                        [rest[0] + c[0], rest[1] + c[1], rest[2] + c[2]]
                    }
                    None => rest,
                }
            });
            Ok((mip0, hot))
        })
    }

    fn level_filter(&self, chain: &ChainSource, roughness: f32, face: usize, samples: u32) -> LevelFilter {
        // Exact sums wherever the CPU would sample: near-far, else one set.
        let auto = LevelFilter::new(chain, roughness, face, samples);
        if auto.is_exact() {
            return auto;
        }
        let near_far = LevelFilter::with_method(chain, roughness, face, samples, RestMethod::NearFar);
        if near_far.is_exact() {
            return near_far;
        }
        LevelFilter::with_method(chain, roughness, face, samples, RestMethod::Exact)
    }

    fn level(&self, chain: &ChainSource, filter: &LevelFilter, face: usize) -> Result<HdrImage, DeviceError> {
        let (alpha, hot, hot_scale, rest) = filter.parts();
        if matches!(rest, RestSets::Sampled) {
            // A sampled filter handed in from elsewhere: the GPU's own filters are exact.
            return Ok(filter.bake_strip(chain, face));
        }
        let face = face.max(1);
        let (w, h) = Layout::CubeStrip.dims_for_size(face);
        let a2 = alpha * alpha;
        let hot_factor = (a2 as f64 / std::f64::consts::PI * hot_scale) as f32;
        let mut texels = Vec::new();
        hot.append_packed(&mut texels);
        let (mode, rest_count, near_far) = match rest {
            RestSets::One(set) => {
                set.append_packed(&mut texels);
                (0, set.len(), None)
            }
            RestSets::NearFar(nf) => {
                nf.fine.append_packed(&mut texels);
                nf.coarse.append_packed(&mut texels);
                nf.outer.append_packed(&mut texels);
                (1, nf.cell_dirs.len(), Some(nf))
            }
            RestSets::Sampled => unreachable!("handled above"),
        };
        let coarse_offset = hot.len() + near_far.map_or(0, |nf| nf.fine.len());
        let outer_offset = coarse_offset + near_far.map_or(0, |nf| nf.coarse.len());
        let tiles_x = w.div_ceil(TILE);
        let tiles_y = h.div_ceil(TILE);
        let (dirs, ranges, limits) = match near_far {
            Some(nf) => (
                nf.cell_dirs.iter().chain(&nf.outer_dirs).map(|d| [d.x, d.y, d.z, 0.0]).collect::<Vec<[f32; 4]>>(),
                nf.cell_ranges
                    .iter()
                    .chain(&nf.outer_cells)
                    .map(|r| [r.start as u32, r.end as u32])
                    .collect::<Vec<[u32; 2]>>(),
                nf.tile_limits(w, h),
            ),
            None => (Vec::new(), Vec::new(), Vec::new()),
        };
        let tiles: Vec<[f32; 4]> =
            limits.iter().flat_map(|(c, l)| [[c[0], c[1], c[2], l[0]], [l[1], 0.0, 0.0, 0.0]]).collect();
        // Texels each tile row sums per output, for chunking.
        let row_terms: Vec<u64> = (0..tiles_y)
            .map(|ty| match near_far {
                None => (hot.len() + rest_count) as u64 * tiles_x as u64,
                Some(nf) => (0..tiles_x)
                    .map(|tx| {
                        let (c, [cos_near, cos_outer]) = limits[ty * tiles_x + tx];
                        let centre = glam::Vec3::from_array(c);
                        let terms: usize = nf
                            .outer_dirs
                            .iter()
                            .zip(&nf.outer_cells)
                            .map(|(od, cells)| {
                                if centre.dot(*od) <= cos_outer {
                                    return 1;
                                }
                                cells
                                    .clone()
                                    .map(|i| {
                                        if centre.dot(nf.cell_dirs[i]) > cos_near {
                                            nf.cell_ranges[i].len()
                                        } else {
                                            1
                                        }
                                    })
                                    .sum()
                            })
                            .sum();
                        (hot.len() + terms) as u64
                    })
                    .sum(),
            })
            .collect();
        let outers = near_far.map_or(0, |nf| nf.outer_dirs.len());
        let params = |first_row: usize| BakeParams {
            sizes: [face as u32, first_row as u32, mode, 0],
            ranges: [0, hot.len() as u32, hot.len() as u32, rest_count as u32],
            more: [coarse_offset as u32, tiles_x as u32, outer_offset as u32, outers as u32],
            values: [0.5 * (a2 - 1.0), hot_factor, 0.0, 0.0],
        };
        self.run_level(&texels, &dirs, &ranges, &tiles, &row_terms, (w, h), params)
    }

    fn irradiance(&self, texels: &TexelSet, size: usize) -> Result<HdrImage, DeviceError> {
        let size = size.max(1);
        let (w, h) = Layout::CubeStrip.dims_for_size(size);
        let mut packed = Vec::new();
        texels.append_packed(&mut packed);
        let (tiles_x, tiles_y) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let row_terms = vec![(texels.len() * tiles_x) as u64; tiles_y];
        let params = |first_row: usize| BakeParams {
            sizes: [size as u32, first_row as u32, 0, 1],
            ranges: [0, 0, 0, texels.len() as u32],
            more: [0, tiles_x as u32, 0, 0],
            values: [0.0; 4],
        };
        self.run_level(&packed, &[], &[], &[], &row_terms, (w, h), params)
    }

    fn lut(&self, size: usize, masking: Masking, samples: u32) -> Result<HdrImage, DeviceError> {
        let size = size.max(1);
        self.scoped("BRDF LUT", || {
            let bytes = (size * size * 16) as u64;
            let out = self.output("the LUT", bytes)?;
            // Rows in chunks, so that no submission holds more than PAIRS_PER_SUBMIT samples.
            let rows_per = ((PAIRS_PER_SUBMIT / (size as u64 * samples.max(1) as u64)).max(1) as usize).min(size);
            let mut first = 0;
            while first < size {
                let last = (first + rows_per).min(size);
                let params = self.uniform(&BakeParams {
                    sizes: [size as u32, samples.max(1), super::codes::masking(masking), first as u32],
                    ranges: [last as u32, 0, 0, 0],
                    ..Default::default()
                });
                let group = self.group(&self.lut, &params, &[(8, &out)]);
                self.dispatch(&self.lut, &group, ((size as u32).div_ceil(8), ((last - first) as u32).div_ceil(8)));
                first = last;
            }
            let data = self.read(&out, bytes)?;
            Ok(Self::image_of(&data, size, size, 1, 0))
        })
    }
}

impl GpuBaker {
    /// A level (or irradiance) pass over `texels` with the near-far tables, in chunks of tile
    /// rows of at most [`PAIRS_PER_SUBMIT`] pairs (`row_terms`: texels summed per output, over
    /// the row's tiles).
    #[allow(clippy::too_many_arguments)]
    fn run_level(
        &self,
        texels: &[[f32; 4]],
        dirs: &[[f32; 4]],
        ranges: &[[u32; 2]],
        tiles: &[[f32; 4]],
        row_terms: &[u64],
        (w, h): (usize, usize),
        params: impl Fn(usize) -> BakeParams,
    ) -> Result<HdrImage, DeviceError> {
        self.scoped("glossy level", || {
            let texel_buffer = self.input("the level's texels", bytemuck::cast_slice(texels))?;
            let dir_buffer = self.input("the near-far cells", bytemuck::cast_slice(dirs))?;
            let range_buffer = self.input("the near-far cell ranges", bytemuck::cast_slice(ranges))?;
            let tile_buffer = self.input("the near-far tiles", bytemuck::cast_slice(tiles))?;
            let out_bytes = (w * h * 16) as u64;
            let out = self.output("the level", out_bytes)?;
            let tiles_x = w.div_ceil(TILE) as u32;
            let outputs_per_tile = (TILE * TILE) as u64;
            let mut first = 0;
            while first < row_terms.len() {
                let mut last = first + 1;
                let mut pairs = row_terms[first] * outputs_per_tile;
                while last < row_terms.len() && pairs + row_terms[last] * outputs_per_tile <= PAIRS_PER_SUBMIT {
                    pairs += row_terms[last] * outputs_per_tile;
                    last += 1;
                }
                let p = self.uniform(&params(first));
                let group = self.group(
                    &self.level,
                    &p,
                    &[(3, &texel_buffer), (4, &dir_buffer), (5, &range_buffer), (6, &tile_buffer), (7, &out)],
                );
                self.dispatch(&self.level, &group, (tiles_x, (last - first) as u32));
                first = last;
            }
            let data = self.read(&out, out_bytes)?;
            Ok(Self::image_of(&data, w, h, 1, 0))
        })
    }
}
