//! Batch draws and pdf evaluation over structure-of-arrays slices: what
//! [`EnvSampler::sample`] and [`EnvSampler::pdf`] give, lane for lane and bit for bit, several
//! times faster.
//!
//! Where the scalar calls spend their time, and what the batch does instead:
//! - Direction to texel: two `atan2` per direction. A block's directions are classified at once
//!   by a branch-free f32 kernel compiled for AVX-512 and AVX2 and picked at run time
//!   (`multiversion`; SSE2 elsewhere); the few lanes within the f32 error band of a texel edge
//!   are classified again in f64, one by one, exactly as the scalar path does.
//! - Table reads: a pdf is one read of the f32 weights (or alias table), a draw four
//!   dependent reads (marginal, guide, block CDF, weights). A block goes through them stage by stage,
//!   each stage prefetching, for the whole block, the lines the next stage reads, so a block's
//!   cache misses overlap instead of queueing one after another.
//! - Threads: rayon over chunks of [`PARALLEL_CHUNK`] lanes.
//!
//! Uniform numbers stay f64 (as for [`EnvSampler::sample`]): with f32 ones a texel holding less
//! than 2^-24 of its row could never be drawn.

// The kernels index several equal-length arrays with one counter: that is the form the
// compiler vectorises, and it reads more plainly than zipped iterators of four slices.
#![allow(clippy::needless_range_loop)]

use super::distribution::TexelSample;
use super::env::{EnvSampler, Kind, Table};
use super::warp;
use crate::mapping::equirect;
use glam::Vec3;
use rayon::prelude::*;

/// Lanes a kernel block holds (the prefetch distance).
pub const BLOCK: usize = 1024;

/// Largest map (in texels) whose batch pdfs read an f32 density table built for them (16 MB,
/// within the last-level cache): where the table reads hit the caches, a pdf is bound by its
/// instructions, and one gather beats a weight gather, a row-factor gather and a product
/// (1K maps: 0.78-0.89x without it). Larger maps read the CDF's weights, where the memory
/// latency hides the product and a second table would cost its build and its memory.
pub const MAX_DENSITY_TEXELS: usize = 1 << 22;

/// Weight tables larger than this (beyond the caches) get their lines prefetched.
const PREFETCH_TABLE_BYTES: usize = 8 << 20;

/// Lanes the CDF-table pdf kernel takes at a time: its per-block costs (the f64 pass over
/// unclear lanes, the prefetch loop, the kernels' entry) are paid once per this many lanes.
const DENSITY_BLOCK: usize = 4096;

/// Lanes between a block's prefetches and its gathers when the weights are beyond the caches
/// (64 to 4096 measured alike on an 8K map; 512 was as good as any).
const PREFETCH_BLOCK: usize = 512;

/// Lanes a rayon task takes.
pub const PARALLEL_CHUNK: usize = 1 << 14;

/// Directions and their densities as structure of arrays.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DirectionBatch {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
    /// Solid-angle density of each direction.
    pub pdf: Vec<f32>,
}

impl DirectionBatch {
    /// `n` lanes of zeros.
    pub fn zeroed(n: usize) -> Self {
        DirectionBatch { x: vec![0.0; n], y: vec![0.0; n], z: vec![0.0; n], pdf: vec![0.0; n] }
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Lane `i`'s direction.
    #[inline]
    pub fn direction(&self, i: usize) -> Vec3 {
        Vec3::new(self.x[i], self.y[i], self.z[i])
    }
}

#[inline(always)]
pub(crate) fn prefetch_line<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is a hint; it never faults, whatever the address.
    #[allow(unused_unsafe)]
    unsafe {
        core::arch::x86_64::_mm_prefetch(p as *const i8, core::arch::x86_64::_MM_HINT_T0)
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// The texels of a block's lanes.
struct Texels {
    x: [u32; BLOCK],
    y: [u32; BLOCK],
}

impl Default for Texels {
    fn default() -> Self {
        Texels { x: [0; BLOCK], y: [0; BLOCK] }
    }
}

/// Equirect texels of a block of directions: the f32 half of [`equirect::dir_to_texel`] for
/// every lane (vectorised), then the f64 answer for lanes near an edge.
#[allow(clippy::too_many_arguments)]
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx512bw", "x86_64+avx2+fma"))]
fn classify_f32(
    x: &[f32],
    y: &[f32],
    z: &[f32],
    width: u32,
    height: u32,
    ix: &mut [u32],
    iy: &mut [u32],
    clear: &mut [bool],
) {
    let n = x.len();
    let (y, z, ix, iy, clear) = (&y[..n], &z[..n], &mut ix[..n], &mut iy[..n], &mut clear[..n]);
    for i in 0..n {
        let (tx, ty, c) = equirect::texel_f32(Vec3::new(x[i], y[i], z[i]), width, height);
        ix[i] = tx;
        iy[i] = ty;
        clear[i] = c;
    }
}

/// `idx[i] = y * width + x` and `row[i] = y` of lane i's equirect texel by the f32
/// classification, `clear[i]` whether that is certain (the lane is not within the f32 error
/// band of an edge); returns the number of lanes that are not clear. [`classify_f32`]'s twin
/// for the CDF-table pdf, which wants flat indices: writing `x` and `y` and combining them in a
/// second pass measured 25% slower there.
#[allow(clippy::too_many_arguments)]
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx512bw", "x86_64+avx2+fma"))]
fn texel_indices(
    x: &[f32],
    y: &[f32],
    z: &[f32],
    width: u32,
    height: u32,
    idx: &mut [u32],
    row: &mut [u32],
    clear: &mut [bool],
) -> u32 {
    let n = x.len();
    let (y, z, idx, row, clear) = (&y[..n], &z[..n], &mut idx[..n], &mut row[..n], &mut clear[..n]);
    let mut unclear = 0u32;
    for i in 0..n {
        let (tx, ty, c) = equirect::texel_f32(Vec3::new(x[i], y[i], z[i]), width, height);
        idx[i] = ty * width + tx;
        row[i] = ty;
        clear[i] = c;
        unclear += (!c) as u32;
    }
    unclear
}

/// `out[i] = table[idx[i]]`, every index in bounds.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx512bw", "x86_64+avx2+fma"))]
fn gather(table: &[f32], idx: &[u32], out: &mut [f32]) {
    let n = out.len();
    let idx = &idx[..n];
    assert!(idx.iter().fold(0u32, |m, &i| m.max(i)) < table.len() as u32 || n == 0, "gather: index out of range");
    for i in 0..n {
        // SAFETY: every index was checked against the table's length just above.
        out[i] = unsafe { *table.get_unchecked(idx[i] as usize) };
    }
}

/// `out[i] = (weights[idx[i]] * row_factor[row[i]]) as f32`: the solid-angle pdf of each
/// lane's texel, as [`EnvSampler::pdf`] computes it (in f64), every index in bounds.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx512bw", "x86_64+avx2+fma"))]
fn texel_densities(weights: &[f32], row_factor: &[f64], idx: &[u32], row: &[u32], out: &mut [f32]) {
    let n = out.len();
    let (idx, row) = (&idx[..n], &row[..n]);
    assert!(idx.iter().fold(0u32, |m, &i| m.max(i)) < weights.len() as u32 || n == 0, "pdf: texel out of range");
    assert!(row.iter().fold(0u32, |m, &i| m.max(i)) < row_factor.len() as u32 || n == 0, "pdf: row out of range");
    for i in 0..n {
        // SAFETY: every index and row was checked against its table's length just above.
        unsafe {
            let w = *weights.get_unchecked(idx[i] as usize) as f64;
            out[i] = (w * *row_factor.get_unchecked(row[i] as usize)) as f32;
        }
    }
}

fn classify(x: &[f32], y: &[f32], z: &[f32], width: usize, height: usize, ix: &mut [u32], iy: &mut [u32]) {
    let mut clear = [false; BLOCK];
    classify_f32(x, y, z, width as u32, height as u32, ix, iy, &mut clear[..x.len()]);
    for i in 0..x.len() {
        if !clear[i] {
            let (tx, ty) = equirect::dir_to_texel_f64(Vec3::new(x[i], y[i], z[i]), width, height);
            ix[i] = tx as u32;
            iy[i] = ty as u32;
        }
    }
}

impl EnvSampler {
    /// `out[i] = self.pdf((x[i], y[i], z[i]))` for every lane (unit directions), in parallel.
    pub fn pdf_batch(&self, x: &[f32], y: &[f32], z: &[f32], out: &mut [f32]) {
        let n = out.len();
        assert!(x.len() == n && y.len() == n && z.len() == n, "pdf_batch: slices of different lengths");
        self.prepare_density_texels(n);
        out.par_chunks_mut(PARALLEL_CHUNK).enumerate().for_each(|(c, chunk)| {
            let o = c * PARALLEL_CHUNK;
            let e = o + chunk.len();
            self.pdf_chunk(&x[o..e], &y[o..e], &z[o..e], chunk);
        });
    }

    /// Build the f32 density of every texel when the map is small enough for the table to stay
    /// in the caches (at most [`MAX_DENSITY_TEXELS`]) and the batch big enough to pay for it (a
    /// pass over the table, about what `texels / 4` lookups cost).
    fn prepare_density_texels(&self, lanes: usize) {
        let texels = self.width * self.height;
        let Table::Cdf(d) = &self.table else { return };
        if self.kind != Kind::EquirectSolidAngle || lanes < texels / 4 || texels > MAX_DENSITY_TEXELS {
            return;
        }
        self.density_texels.get_or_init(|| {
            let mut density: Vec<f32> = crate::alloc::zeroed_vec(texels);
            density.par_chunks_mut(self.width).zip(d.weights().par_chunks(self.width)).enumerate().for_each(
                |(y, (row, weights))| {
                    let factor = self.row_factor[y];
                    for (slot, &w) in row.iter_mut().zip(weights) {
                        *slot = (w as f64 * factor) as f32;
                    }
                },
            );
            density
        });
    }

    fn pdf_chunk(&self, x: &[f32], y: &[f32], z: &[f32], out: &mut [f32]) {
        match self.kind {
            Kind::Uniform => out.fill(warp::UNIFORM_SPHERE_PDF),
            Kind::TexelUv => {
                for i in 0..out.len() {
                    out[i] = self.pdf(Vec3::new(x[i], y[i], z[i]));
                }
            }
            Kind::EquirectSolidAngle if self.density_texels.get().is_some() => {
                let density = self.density_texels.get().expect("checked");
                self.pdf_chunk_from_table(density, x, y, z, out, |idx, _, out| gather(density, idx, out));
            }
            Kind::EquirectSolidAngle if matches!(self.table, Table::Cdf(_)) => {
                let Table::Cdf(d) = &self.table else { unreachable!("matched above") };
                let weights = d.weights();
                self.pdf_chunk_from_table(weights, x, y, z, out, |idx, row, out| {
                    texel_densities(weights, &self.row_factor, idx, row, out)
                });
            }
            Kind::EquirectSolidAngle | Kind::EquirectClassic => {
                // Software pipelining: block b + 1 is classified and its table lines prefetched
                // while block b's prefetched lines arrive; then block b reads them.
                let n = out.len();
                let range = |b: usize| b * BLOCK..((b + 1) * BLOCK).min(n);
                let mut cur = Texels::default();
                let mut next = Texels::default();
                self.classify_and_prefetch(x, y, z, range(0), &mut cur);
                for b in 0..n.div_ceil(BLOCK) {
                    if (b + 1) * BLOCK < n {
                        self.classify_and_prefetch(x, y, z, range(b + 1), &mut next);
                    }
                    let r = range(b);
                    self.pdf_from_texels(&cur, &x[r.clone()], &y[r.clone()], &z[r.clone()], &mut out[r]);
                    std::mem::swap(&mut cur, &mut next);
                }
            }
        }
    }

    /// The solid-angle pdf from a per-texel f32 table (the CDF's weights, or the density
    /// table): texel indices and rows for a whole block in one vectorised kernel, the rare
    /// lanes near an edge again in f64, then `finish(indices, rows, out)` reads the table
    /// (vectorised too). Tables beyond the caches get the next block's lines prefetched while
    /// this block gathers.
    fn pdf_chunk_from_table(
        &self,
        table: &[f32],
        x: &[f32],
        y: &[f32],
        z: &[f32],
        out: &mut [f32],
        finish: impl Fn(&[u32], &[u32], &mut [f32]),
    ) {
        let n = out.len();
        let (w, h) = (self.width, self.height);
        let prefetch = std::mem::size_of_val(table) > PREFETCH_TABLE_BYTES;
        // A table beyond the caches: blocks as long as the prefetches the core can keep in
        // flight usefully; else long blocks.
        let block = if prefetch { PREFETCH_BLOCK } else { DENSITY_BLOCK };
        let range = |b: usize| b * block..((b + 1) * block).min(n);
        let indices = |r: std::ops::Range<usize>, (idx, row): &mut (Vec<u32>, Vec<u32>), clear: &mut [bool]| {
            let m = r.len();
            let (xs, ys, zs) = (&x[r.clone()], &y[r.clone()], &z[r]);
            let unclear = texel_indices(xs, ys, zs, w as u32, h as u32, &mut idx[..m], &mut row[..m], &mut clear[..m]);
            if unclear > 0 {
                for i in 0..m {
                    if !clear[i] {
                        let (tx, ty) = equirect::dir_to_texel_f64(Vec3::new(xs[i], ys[i], zs[i]), w, h);
                        (idx[i], row[i]) = ((ty * w + tx) as u32, ty as u32);
                    }
                }
            }
            if prefetch {
                for &i in &idx[..m] {
                    prefetch_line(&table[i as usize]);
                }
            }
        };
        let lanes = || (vec![0u32; DENSITY_BLOCK], vec![0u32; DENSITY_BLOCK]);
        let (mut cur, mut next) = (lanes(), lanes());
        let mut clear = vec![false; DENSITY_BLOCK];
        indices(range(0), &mut cur, &mut clear);
        for b in 0..n.div_ceil(block) {
            if (b + 1) * block < n {
                indices(range(b + 1), &mut next, &mut clear);
            }
            let r = range(b);
            let m = r.len();
            finish(&cur.0[..m], &cur.1[..m], &mut out[r]);
            std::mem::swap(&mut cur, &mut next);
        }
    }

    fn classify_and_prefetch(&self, x: &[f32], y: &[f32], z: &[f32], r: std::ops::Range<usize>, t: &mut Texels) {
        let n = r.len();
        classify(&x[r.clone()], &y[r.clone()], &z[r], self.width, self.height, &mut t.x[..n], &mut t.y[..n]);
        match &self.table {
            Table::Cdf(d) => {
                let weights = d.weights();
                for i in 0..n {
                    prefetch_line(&weights[t.y[i] as usize * self.width + t.x[i] as usize]);
                }
            }
            Table::Alias(a) => {
                let bins = a.bins();
                for i in 0..n {
                    prefetch_line(&bins[t.y[i] as usize * self.width + t.x[i] as usize]);
                }
            }
            Table::None => {}
        }
    }

    fn pdf_from_texels(&self, t: &Texels, x: &[f32], y: &[f32], z: &[f32], out: &mut [f32]) {
        let n = out.len();
        let mut value = [0.0f64; BLOCK];
        match &self.table {
            Table::Cdf(d) => {
                for i in 0..n {
                    let (tx, ty) = (t.x[i] as usize, t.y[i] as usize);
                    value[i] = d.weight(tx, ty) as f64 * self.row_factor[ty];
                }
            }
            Table::Alias(a) => {
                for i in 0..n {
                    let (tx, ty) = (t.x[i] as usize, t.y[i] as usize);
                    value[i] = a.weight(tx, ty) as f64 * self.row_factor[ty];
                }
            }
            Table::None => {}
        }
        if self.kind == Kind::EquirectSolidAngle {
            for i in 0..n {
                out[i] = value[i] as f32;
            }
        } else {
            for i in 0..n {
                out[i] = self.classic_pdf(value[i], Vec3::new(x[i], y[i], z[i]));
            }
        }
    }

    /// Draw one direction per lane from `u = (u0[i], u1[i])` (as [`Self::sample`] does), in
    /// parallel; `out` is resized to the lanes.
    pub fn sample_batch(&self, u0: &[f64], u1: &[f64], out: &mut DirectionBatch) {
        let n = u0.len();
        assert_eq!(u1.len(), n, "sample_batch: slices of different lengths");
        for v in [&mut out.x, &mut out.y, &mut out.z, &mut out.pdf] {
            v.resize(n, 0.0);
        }
        let DirectionBatch { x, y, z, pdf } = out;
        x.par_chunks_mut(PARALLEL_CHUNK)
            .zip(y.par_chunks_mut(PARALLEL_CHUNK))
            .zip(z.par_chunks_mut(PARALLEL_CHUNK))
            .zip(pdf.par_chunks_mut(PARALLEL_CHUNK))
            .enumerate()
            .for_each(|(c, (((x, y), z), pdf))| {
                let o = c * PARALLEL_CHUNK;
                for s in (0..x.len()).step_by(BLOCK) {
                    let e = (s + BLOCK).min(x.len());
                    self.sample_block(
                        &u0[o + s..o + e],
                        &u1[o + s..o + e],
                        [&mut x[s..e], &mut y[s..e], &mut z[s..e], &mut pdf[s..e]],
                    );
                }
            });
    }

    fn sample_block(&self, u0: &[f64], u1: &[f64], [x, y, z, pdf]: [&mut [f32]; 4]) {
        let n = u0.len();
        if self.kind == Kind::Uniform {
            for i in 0..n {
                let d = warp::sample_uniform_sphere([u0[i] as f32, u1[i] as f32]);
                (x[i], y[i], z[i], pdf[i]) = (d.x, d.y, d.z, warp::UNIFORM_SPHERE_PDF);
            }
            return;
        }
        let mut texels = [TexelSample { x: 0, y: 0, pmf: 0.0, conditional: 0.0, weight: 0.0, frac: [0.0; 2] }; BLOCK];
        let texels = &mut texels[..n];
        match &self.table {
            Table::Cdf(d) => d.sample_texels(u0, u1, texels),
            Table::Alias(a) => {
                let mut rows = [(0usize, 0.0f64); BLOCK];
                for i in 0..n {
                    rows[i] = a.sample_row(u1[i]);
                    let col = ((u0[i].clamp(0.0, 1.0) * self.width as f64) as usize).min(self.width - 1);
                    prefetch_line(&a.bins()[rows[i].0 * self.width + col]);
                }
                for i in 0..n {
                    let (row, rem_y) = rows[i];
                    let (tx, weight, fx) = a.sample_in_row(row, u0[i]);
                    texels[i] = TexelSample { x: tx, y: row, pmf: 0.0, conditional: 0.0, weight, frac: [fx, rem_y] };
                }
            }
            Table::None => unreachable!("only uniform samplers have no table"),
        }
        if self.kind == Kind::EquirectSolidAngle && self.width >= 256 {
            // Table reads first, lane by lane; then the arithmetic on whole arrays, vectorised.
            let mut g = SolidAngleInputs::default();
            let (columns, rows) = (self.column_table(), self.row_cos());
            let step = 2.0 * std::f64::consts::PI / self.width as f64;
            for (i, t) in texels.iter().enumerate() {
                (g.c0[i], g.s0[i]) = columns[t.x];
                (g.r0[i], g.r1[i]) = (rows[t.y], rows[t.y + 1]);
                g.delta[i] = t.frac[0] * step;
                g.frac_v[i] = t.frac[1];
                g.scaled[i] = t.weight as f64 * self.row_factor[t.y];
            }
            solid_angle_directions(&g, n, x, y, z, pdf);
            return;
        }
        for (i, t) in texels.iter().enumerate() {
            let s = self.sample_from_texel(t.x, t.y, t.weight as f64, t.frac);
            (x[i], y[i], z[i], pdf[i]) = (s.direction.x, s.direction.y, s.direction.z, s.pdf);
        }
    }
}

/// Per-lane inputs of the solid-angle direction arithmetic.
struct SolidAngleInputs {
    c0: [f64; BLOCK],
    s0: [f64; BLOCK],
    delta: [f64; BLOCK],
    r0: [f64; BLOCK],
    r1: [f64; BLOCK],
    frac_v: [f64; BLOCK],
    /// The texel value times its row factor: the density.
    scaled: [f64; BLOCK],
}

impl Default for SolidAngleInputs {
    fn default() -> Self {
        let z = [0.0; BLOCK];
        SolidAngleInputs { c0: z, s0: z, delta: z, r0: z, r1: z, frac_v: z, scaled: z }
    }
}

/// The directions and densities of `n` lanes: the arithmetic of
/// [`EnvSampler::solid_angle_direction`], the same per lane, vectorised across lanes.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx512bw", "x86_64+avx2+fma"))]
fn solid_angle_directions(
    g: &SolidAngleInputs,
    n: usize,
    x: &mut [f32],
    y: &mut [f32],
    z: &mut [f32],
    pdf: &mut [f32],
) {
    let (x, y, z, pdf) = (&mut x[..n], &mut y[..n], &mut z[..n], &mut pdf[..n]);
    for i in 0..n {
        let (cos_p, sin_p) = super::env::rotate_by_offset(g.c0[i], g.s0[i], g.delta[i]);
        let d = super::env::solid_angle_direction_from(cos_p, sin_p, g.r0[i], g.r1[i], g.frac_v[i]);
        (x[i], y[i], z[i]) = (d.x, d.y, d.z);
        pdf[i] = g.scaled[i] as f32;
    }
}

/// Lanes the array-of-structs helpers convert to structure of arrays at a time.
const AOS_STAGE: usize = 4096;

impl EnvSampler {
    /// `out[i] = self.pdf(dirs[i])` through the batch kernels, for callers that hold
    /// directions as `Vec3`s (converted to structure of arrays a few thousand at a time).
    pub fn pdf_directions(&self, dirs: &[Vec3], out: &mut [f32]) {
        assert_eq!(dirs.len(), out.len(), "pdf_directions: slices of different lengths");
        self.prepare_density_texels(dirs.len());
        out.par_chunks_mut(AOS_STAGE).zip(dirs.par_chunks(AOS_STAGE)).for_each(|(out, dirs)| {
            let mut soa = [[0.0f32; AOS_STAGE]; 3];
            for (i, d) in dirs.iter().enumerate() {
                (soa[0][i], soa[1][i], soa[2][i]) = (d.x, d.y, d.z);
            }
            let n = dirs.len();
            self.pdf_chunk(&soa[0][..n], &soa[1][..n], &soa[2][..n], out);
        });
    }

    /// The pdf at the centre of every texel of a `width x height` equirect grid (row-major),
    /// through the batch kernels: the heatmaps' grid.
    pub fn pdf_equirect_grid(&self, width: usize, height: usize) -> Vec<f32> {
        let mut out = vec![0.0f32; width * height];
        self.prepare_density_texels(out.len());
        out.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
            let v = (y as f32 + 0.5) / height as f32;
            for (s, out) in row.chunks_mut(AOS_STAGE).enumerate() {
                let mut soa = [[0.0f32; AOS_STAGE]; 3];
                for i in 0..out.len() {
                    let u = ((s * AOS_STAGE + i) as f32 + 0.5) / width as f32;
                    let d = equirect::uv_to_dir(glam::Vec2::new(u, v));
                    (soa[0][i], soa[1][i], soa[2][i]) = (d.x, d.y, d.z);
                }
                let n = out.len();
                self.pdf_chunk(&soa[0][..n], &soa[1][..n], &soa[2][..n], out);
            }
        });
        out
    }

    /// `out[i] = self.sample(u[i])` through the batch kernels, on the calling thread.
    pub fn sample_into(&self, u: &[[f64; 2]], out: &mut [super::EnvSample]) {
        assert_eq!(u.len(), out.len(), "sample_into: slices of different lengths");
        let mut lanes = [[0.0f32; BLOCK]; 4];
        for (u, out) in u.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
            let n = u.len();
            let (mut u0, mut u1) = ([0.0f64; BLOCK], [0.0f64; BLOCK]);
            for (i, u) in u.iter().enumerate() {
                (u0[i], u1[i]) = (u[0], u[1]);
            }
            let [x, y, z, pdf] = &mut lanes;
            self.sample_block(&u0[..n], &u1[..n], [&mut x[..n], &mut y[..n], &mut z[..n], &mut pdf[..n]]);
            for (i, s) in out.iter_mut().enumerate() {
                *s = super::EnvSample { direction: Vec3::new(x[i], y[i], z[i]), pdf: pdf[i] };
            }
        }
    }
}
