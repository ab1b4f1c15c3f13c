//! Piecewise-constant 1D and 2D distributions over `[0, 1)` and `[0, 1)^2` (pbrt-v4's
//! `PiecewiseConstant1D/2D`), with `sample`, `pdf` and `invert`.
//!
//! Weights are f32 (sanitized: negative or non-finite weights count as 0); sums and CDFs are
//! f64, and so are the uniform numbers taken by `sample`. A one-texel sun 10^9 times brighter
//! than the sky leaves the sky's CDF steps near 10^-13 of its row: in f32 they would round to
//! zero width and those texels (pdf > 0) could never be drawn. A distribution whose weights sum
//! to zero is uniform, and says so with [`Distribution1D::is_degenerate`].

use rayon::prelude::*;

/// A piecewise-constant density over `[0, 1)` with `n` equal bins.
#[derive(Clone, Debug)]
pub struct Distribution1D {
    /// `n + 1` entries, `cdf[0] = 0`, `cdf[n] = 1`.
    cdf: Vec<f64>,
    guide: Vec<u32>,
    /// Sum of the weights (f64 accumulation).
    sum: f64,
}

/// A discrete draw from a [`Distribution1D`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscreteSample {
    pub index: usize,
    /// Probability of the bin.
    pub pmf: f32,
    /// Where `u` fell inside the bin's CDF step, in `[0, 1)`: a fresh uniform number.
    pub remapped: f64,
}

#[inline]
fn clean_weight(w: f32) -> f32 {
    if w.is_finite() && w > 0.0 {
        w
    } else {
        0.0
    }
}

/// Largest f64 below 1, so that sample positions stay inside `[0, 1)`.
pub const ONE_MINUS_EPSILON: f64 = 1.0 - f64::EPSILON / 2.0;

impl Distribution1D {
    pub fn new(weights: &[f32]) -> Self {
        assert!(!weights.is_empty(), "a distribution needs at least one bin");
        let func: Vec<f32> = weights.iter().map(|&w| clean_weight(w)).collect();
        let mut cdf = vec![0.0f64; func.len() + 1];
        let sum = fill_cdf(&func, &mut cdf);
        let mut guide = vec![0u32; guide_len_1d(func.len())];
        fill_guide(&cdf, &mut guide);
        Self { cdf, guide, sum }
    }

    /// Build from f64 weights (the sum and CDF stay in f64).
    pub fn from_f64(weights: &[f64]) -> Self {
        assert!(!weights.is_empty(), "a distribution needs at least one bin");
        let clean: Vec<f64> = weights.iter().map(|&w| if w.is_finite() && w > 0.0 { w } else { 0.0 }).collect();
        let n = clean.len();
        let mut cdf = vec![0.0f64; n + 1];
        let mut acc = 0.0;
        for i in 0..n {
            acc += clean[i];
            cdf[i + 1] = acc;
        }
        let sum = if acc > 0.0 && acc.is_finite() { acc } else { 0.0 };
        for (i, c) in cdf.iter_mut().enumerate() {
            *c = if sum > 0.0 { *c / sum } else { i as f64 / n as f64 };
        }
        cdf[n] = 1.0;
        let mut guide = vec![0u32; guide_len_1d(n)];
        fill_guide(&cdf, &mut guide);
        Self { cdf, guide, sum }
    }

    /// Number of bins.
    pub fn len(&self) -> usize {
        self.cdf.len() - 1
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// True when the weights sum to zero and the distribution fell back to uniform.
    pub fn is_degenerate(&self) -> bool {
        self.sum <= 0.0
    }

    /// Sum of the weights.
    pub fn sum(&self) -> f64 {
        self.sum
    }

    pub fn cdf(&self) -> &[f64] {
        &self.cdf
    }

    /// Probability of bin `i`: the width of its CDF step, which is exactly the probability that
    /// [`Self::sample_discrete`] picks it (for a zero sum, `1 / n`).
    #[inline]
    pub fn pmf(&self, i: usize) -> f32 {
        self.pmf_f64(i) as f32
    }

    #[inline]
    pub fn pmf_f64(&self, i: usize) -> f64 {
        self.cdf[i + 1] - self.cdf[i]
    }

    /// Pick a bin.
    #[inline(always)]
    pub fn sample_discrete(&self, u: f64) -> DiscreteSample {
        let u = u.clamp(0.0, ONE_MINUS_EPSILON);
        let index = guided_search(&self.cdf, &self.guide, u);
        let lo = self.cdf[index];
        let width = self.cdf[index + 1] - lo;
        let remapped = if width > 0.0 { ((u - lo) / width).clamp(0.0, ONE_MINUS_EPSILON) } else { 0.5 };
        DiscreteSample { index, pmf: width as f32, remapped }
    }

    /// Continuous sample in `[0, 1)` with its density.
    #[inline]
    pub fn sample_continuous(&self, u: f64) -> (f64, f32, DiscreteSample) {
        let d = self.sample_discrete(u);
        let n = self.len() as f64;
        let x = ((d.index as f64 + d.remapped) / n).min(ONE_MINUS_EPSILON);
        (x, d.pmf * n as f32, d)
    }

    /// Density at `x in [0, 1)`.
    #[inline]
    pub fn pdf(&self, x: f64) -> f32 {
        let n = self.len();
        let i = ((x.max(0.0) * n as f64) as usize).min(n - 1);
        self.pmf(i) * n as f32
    }

    /// The `u` that [`Self::sample_discrete`] maps to bin `index` at `remapped`.
    #[inline]
    pub fn invert_discrete(&self, index: usize, remapped: f64) -> f64 {
        let lo = self.cdf[index];
        lo + remapped.clamp(0.0, 1.0) * (self.cdf[index + 1] - lo)
    }

    /// The `u` that [`Self::sample_continuous`] maps to `x`.
    #[inline]
    pub fn invert(&self, x: f64) -> f64 {
        let n = self.len();
        let xn = x.clamp(0.0, 1.0) * n as f64;
        let i = (xn as usize).min(n - 1);
        self.invert_discrete(i, xn - i as f64)
    }
}

/// Guide entries per bin: a guide table of `n / GUIDE_BINS_PER_ENTRY` entries narrows each
/// search to a few bins (Chen and Asau's indexed search), so a draw touches one or two cache
/// lines of the CDF instead of ~log2(n) scattered ones.
const GUIDE_BINS_PER_ENTRY: usize = 4;

pub(crate) fn guide_len(n: usize) -> usize {
    (n / GUIDE_BINS_PER_ENTRY).max(1) + 1
}

/// A 1D distribution (an image's marginal over rows: a few thousand bins) is small enough for
/// a guide entry every half bin, which leaves a draw next to no search at all.
fn guide_len_1d(n: usize) -> usize {
    2 * n + 1
}

/// `guide[k]` = the bin holding `u = k / G` (largest `i < n` with `cdf[i] <= k / G`), and
/// `guide[G] = n - 1`.
pub(crate) fn fill_guide(cdf: &[f64], guide: &mut [u32]) {
    let n = cdf.len() - 1;
    let g = guide.len() - 1;
    let mut i = 0usize;
    for (k, slot) in guide[..g].iter_mut().enumerate() {
        let target = k as f64 / g as f64;
        while i + 1 < n && cdf[i + 1] <= target {
            i += 1;
        }
        *slot = i as u32;
    }
    guide[g] = (n - 1) as u32;
}

/// Largest `i < n` with `cdf[i] <= u` (so zero-width bins are skipped), using the guide.
#[inline]
pub(crate) fn guided_search(cdf: &[f64], guide: &[u32], u: f64) -> usize {
    let g = guide.len() - 1;
    let k = ((u * g as f64) as usize).min(g - 1);
    let lo = guide[k] as usize;
    let hi = guide[k + 1] as usize;
    lo + cdf[lo + 1..=hi].partition_point(|&c| c <= u)
}

/// `weight` if it is a usable weight, else 0 (the distributions' sanitizing rule).
#[inline]
pub(crate) fn clean(weight: f32) -> f32 {
    clean_weight(weight)
}

/// Fill `cdf` (len `func.len() + 1`) from sanitized weights; returns their f64 sum. A zero sum
/// gives the uniform CDF.
fn fill_cdf(func: &[f32], cdf: &mut [f64]) -> f64 {
    for (slot, &f) in cdf[1..].iter_mut().zip(func) {
        *slot = f as f64;
    }
    prefix_to_cdf(cdf)
}

/// Turn `cdf[1..]`, holding sanitized weights, into the normalized CDF in place (`cdf[0] = 0`);
/// returns the weights' f64 sum. A zero sum gives the uniform CDF.
///
/// The running sum goes in four independent chains, one per quarter of the row, whose offsets
/// are added in the normalising pass: a single chain of dependent f64 additions was the longest
/// part of an 8K row's build.
fn prefix_to_cdf(cdf: &mut [f64]) -> f64 {
    let n = cdf.len() - 1;
    cdf[0] = 0.0;
    // Quarters 0-2 hold `quarter` weights each, quarter 3 the rest.
    let quarter = n / 4;
    let mut acc = [0.0f64; 4];
    {
        let (q0, rest) = cdf[1..].split_at_mut(quarter);
        let (q1, rest) = rest.split_at_mut(quarter);
        let (q2, q3) = rest.split_at_mut(quarter);
        let (q3_head, q3_tail) = q3.split_at_mut(quarter);
        for j in 0..quarter {
            acc[0] += q0[j];
            q0[j] = acc[0];
            acc[1] += q1[j];
            q1[j] = acc[1];
            acc[2] += q2[j];
            q2[j] = acc[2];
            acc[3] += q3_head[j];
            q3_head[j] = acc[3];
        }
        for c in q3_tail.iter_mut() {
            acc[3] += *c;
            *c = acc[3];
        }
    }
    let offset = [0.0, acc[0], acc[0] + acc[1], (acc[0] + acc[1]) + acc[2]];
    let sum = offset[3] + acc[3];
    if !(sum > 0.0 && sum.is_finite()) {
        for (i, c) in cdf.iter_mut().enumerate() {
            *c = i as f64 / n as f64;
        }
        return 0.0;
    }
    let inv = 1.0 / sum;
    for (q, part) in cdf[1..].chunks_mut(quarter.max(1)).enumerate() {
        let o = offset[q.min(3)];
        for c in part {
            *c = (*c + o) * inv;
        }
    }
    cdf[n] = 1.0;
    sum
}

/// A piecewise-constant density over `[0,1)^2`: a marginal over rows (v) and a conditional
/// per row (u). Row-major weights, row 0 at `v = 0`.
#[derive(Clone, Debug)]
pub struct Distribution2D {
    width: usize,
    height: usize,
    /// Conditional CDFs, `width + 1` per row.
    cdf: Vec<f64>,
    /// Guide tables, `guide_len(width)` per row.
    guide: Vec<u32>,
    /// Over rows: each row's weight sum times its row factor.
    marginal: Distribution1D,
}

/// A texel drawn from a [`Distribution2D`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TexelSample {
    pub x: usize,
    pub y: usize,
    /// Probability of the texel.
    pub pmf: f32,
    /// The texel's step in its row's conditional CDF (`pmf = row pmf x conditional`).
    pub conditional: f64,
    /// Fresh uniform numbers inside the texel (u then v direction).
    pub frac: [f64; 2],
}

impl Distribution2D {
    /// Build from row-major weights (`width * height`), in parallel over rows.
    pub fn new(weights: &[f32], width: usize, height: usize) -> Self {
        Self::from_fn(width, height, |x, y| weights[y * width + x])
    }

    /// Build from a weight function, in parallel over rows.
    pub fn from_fn(width: usize, height: usize, weight: impl Fn(usize, usize) -> f32 + Sync) -> Self {
        Self::from_fn_scaled(width, height, weight, |_| 1.0)
    }

    /// Build from weights `weight(x, y) * row_scale(y)`: the conditionals hold `weight`, the
    /// marginal the scaled row sums.
    pub fn from_fn_scaled(
        width: usize,
        height: usize,
        weight: impl Fn(usize, usize) -> f32 + Sync,
        row_scale: impl Fn(usize) -> f64,
    ) -> Self {
        assert!(width > 0 && height > 0, "a distribution needs at least one texel");
        let mut func = crate::alloc::filled_vec(width * height, 0.0f32);
        func.par_chunks_mut(width).enumerate().for_each(|(y, f)| {
            for (x, v) in f.iter_mut().enumerate() {
                *v = weight(x, y);
            }
        });
        Self::from_func(func, width, height, row_scale)
    }

    /// Build from an owned weight buffer (row-major, sanitized) and a per-row factor (e.g. an
    /// equirect row's texel solid angle, so the conditionals need not include it).
    pub fn from_func(func: Vec<f32>, width: usize, height: usize, row_scale: impl Fn(usize) -> f64) -> Self {
        assert!(width > 0 && height > 0 && func.len() == width * height, "weights must fill the grid");
        let (d, _) = Self::from_rows(
            width,
            height,
            |y, weights| {
                for (slot, &f) in weights.iter_mut().zip(&func[y * width..(y + 1) * width]) {
                    *slot = clean_weight(f) as f64;
                }
            },
            row_scale,
        );
        d
    }

    /// Build row by row: `fill(y, weights)` writes row `y`'s weights (f64 values of sanitized
    /// f32 weights, `width` of them) straight into the CDF's storage and may return what it
    /// learned of the row; the CDF and guide of the row are made right after, while it is in
    /// cache, so the whole build is one pass over memory. Rows run in parallel.
    pub fn from_rows<R: Send>(
        width: usize,
        height: usize,
        fill: impl Fn(usize, &mut [f64]) -> R + Sync,
        row_scale: impl Fn(usize) -> f64,
    ) -> (Self, Vec<R>) {
        assert!(width > 0 && height > 0, "a distribution needs at least one texel");
        // Fresh zero pages: writing zeros first would be a second pass over hundreds of MB for
        // an 8K map.
        let mut cdf: Vec<f64> = crate::alloc::zeroed_vec((width + 1) * height);
        let gl = guide_len(width);
        let mut guide: Vec<u32> = crate::alloc::zeroed_vec(gl * height);
        let mut row_sums = vec![0.0f64; height];
        let learned: Vec<R> = cdf
            .par_chunks_mut(width + 1)
            .zip(guide.par_chunks_mut(gl))
            .zip(row_sums.par_iter_mut())
            .enumerate()
            .map(|(y, ((c, g), s))| {
                let r = fill(y, &mut c[1..]);
                *s = prefix_to_cdf(c);
                fill_guide(c, g);
                r
            })
            .collect();
        let scaled: Vec<f64> = row_sums.iter().enumerate().map(|(y, s)| s * row_scale(y).max(0.0)).collect();
        let marginal = Distribution1D::from_f64(&scaled);
        (Self { width, height, cdf, guide, marginal }, learned)
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    /// Sum of all weights.
    pub fn sum(&self) -> f64 {
        self.marginal.sum
    }
    pub fn is_degenerate(&self) -> bool {
        self.marginal.sum <= 0.0
    }
    /// All conditional CDFs, `width + 1` entries a row.
    #[inline]
    pub(crate) fn cdf_rows(&self) -> &[f64] {
        &self.cdf
    }

    /// Probability of row `y` (the marginal's step).
    #[inline]
    pub(crate) fn row_pmf(&self, y: usize) -> f64 {
        self.marginal.pmf_f64(y)
    }

    /// Width of texel `x`'s step in row `y`'s conditional CDF.
    #[inline]
    pub(crate) fn conditional(&self, x: usize, y: usize) -> f64 {
        let c = self.row_cdf(y);
        c[x + 1] - c[x]
    }

    #[inline]
    fn row_cdf(&self, y: usize) -> &[f64] {
        &self.cdf[y * (self.width + 1)..(y + 1) * (self.width + 1)]
    }

    /// Probability of texel `(x, y)`: the product of the marginal and conditional CDF steps,
    /// i.e. exactly how often [`Self::sample_texel`] picks it. (Reading the CDF rather than the
    /// weights also keeps a draw to the cache lines the search already touched.)
    #[inline]
    pub fn pmf(&self, x: usize, y: usize) -> f32 {
        let cdf = self.row_cdf(y);
        (self.marginal.pmf_f64(y) * (cdf[x + 1] - cdf[x])) as f32
    }

    /// Draw a texel with `u = [u_for_x, u_for_y]`.
    #[inline]
    pub fn sample_texel(&self, u: [f64; 2]) -> TexelSample {
        let row = self.marginal.sample_discrete(u[1]);
        let y = row.index;
        let cdf = self.row_cdf(y);
        let gl = guide_len(self.width);
        let guide = &self.guide[y * gl..(y + 1) * gl];
        let uc = u[0].clamp(0.0, ONE_MINUS_EPSILON);
        let x = guided_search(cdf, guide, uc);
        let lo = cdf[x];
        let width = cdf[x + 1] - lo;
        let fx = if width > 0.0 { ((uc - lo) / width).clamp(0.0, ONE_MINUS_EPSILON) } else { 0.5 };
        let pmf = (self.marginal.pmf_f64(y) * width) as f32;
        TexelSample { x, y, pmf, conditional: width, frac: [fx, row.remapped] }
    }

    /// [`Self::sample_texel`] for a block of `u = (u0[i], u1[i])`, lane for lane the same; the
    /// three dependent reads of a draw (marginal, guide, conditional CDF) go stage by stage over
    /// the block, each stage prefetching what the next one reads.
    pub(crate) fn sample_texels(&self, u0: &[f64], u1: &[f64], out: &mut [TexelSample]) {
        const B: usize = super::batch::BLOCK;
        let n = out.len();
        assert!(n <= B && u0.len() == n && u1.len() == n);
        let gl = guide_len(self.width);
        let g = gl - 1;
        let mut rows = [(0usize, 0.0f64, 0.0f64); B];
        let mut at = [0usize; B];
        for i in 0..n {
            let row = self.marginal.sample_discrete(u1[i]);
            let uc = u0[i].clamp(0.0, ONE_MINUS_EPSILON);
            let k = ((uc * g as f64) as usize).min(g - 1);
            rows[i] = (row.index, row.remapped, uc);
            at[i] = row.index * gl + k;
            super::batch::prefetch_line(&self.guide[at[i]]);
        }
        let mut range = [(0usize, 0usize); B];
        for i in 0..n {
            range[i] = (self.guide[at[i]] as usize, self.guide[at[i] + 1] as usize);
            super::batch::prefetch_line(&self.cdf[rows[i].0 * (self.width + 1) + range[i].0]);
        }
        for i in 0..n {
            let (y, remapped, uc) = rows[i];
            let (lo, hi) = range[i];
            let cdf = self.row_cdf(y);
            let x = lo + cdf[lo + 1..=hi].partition_point(|&c| c <= uc);
            let c_lo = cdf[x];
            let width = cdf[x + 1] - c_lo;
            let fx = if width > 0.0 { ((uc - c_lo) / width).clamp(0.0, ONE_MINUS_EPSILON) } else { 0.5 };
            let pmf = (self.marginal.pmf_f64(y) * width) as f32;
            out[i] = TexelSample { x, y, pmf, conditional: width, frac: [fx, remapped] };
        }
    }

    /// Continuous sample in `[0,1)^2` and its density.
    #[inline]
    pub fn sample_continuous(&self, u: [f64; 2]) -> ([f64; 2], f32) {
        let t = self.sample_texel(u);
        let uv = [
            ((t.x as f64 + t.frac[0]) / self.width as f64).min(ONE_MINUS_EPSILON),
            ((t.y as f64 + t.frac[1]) / self.height as f64).min(ONE_MINUS_EPSILON),
        ];
        (uv, t.pmf * (self.width * self.height) as f32)
    }

    /// Density at `uv`.
    #[inline]
    pub fn pdf(&self, uv: [f64; 2]) -> f32 {
        let x = ((uv[0].max(0.0) * self.width as f64) as usize).min(self.width - 1);
        let y = ((uv[1].max(0.0) * self.height as f64) as usize).min(self.height - 1);
        self.pmf(x, y) * (self.width * self.height) as f32
    }

    /// The `u` that [`Self::sample_texel`] maps to texel `(x, y)` at `frac`.
    pub fn invert_texel(&self, x: usize, y: usize, frac: [f64; 2]) -> [f64; 2] {
        let cdf = self.row_cdf(y);
        let ux = cdf[x] + frac[0].clamp(0.0, 1.0) * (cdf[x + 1] - cdf[x]);
        let uy = self.marginal.invert_discrete(y, frac[1]);
        [ux, uy]
    }

    /// The `u` that [`Self::sample_continuous`] maps to `uv`.
    pub fn invert(&self, uv: [f64; 2]) -> [f64; 2] {
        let fx = uv[0].clamp(0.0, 1.0) * self.width as f64;
        let fy = uv[1].clamp(0.0, 1.0) * self.height as f64;
        let x = (fx as usize).min(self.width - 1);
        let y = (fy as usize).min(self.height - 1);
        self.invert_texel(x, y, [fx - x as f64, fy - y as f64])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_four_chain_prefix_is_a_normalised_monotone_cdf_close_to_the_serial_sum() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut rows: Vec<Vec<f64>> = (1..=11).map(|n| (0..n).map(|_| uniform()).collect()).collect();
        rows.push((0..8193).map(|_| uniform()).collect());
        // A one-texel sun 1e9 times the sky, in the second quarter.
        let mut stiff = vec![1.0; 1000];
        stiff[300] = 1e9;
        rows.push(stiff);
        // Zero-width bins and a zero tail.
        rows.push(vec![0.0, 2.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0]);
        for weights in rows {
            let n = weights.len();
            let mut cdf = vec![0.0; n + 1];
            cdf[1..].copy_from_slice(&weights);
            let sum = prefix_to_cdf(&mut cdf);
            let serial: f64 = weights.iter().sum();
            assert!((sum - serial).abs() <= 1e-12 * serial, "n {n}: sum {sum} vs {serial}");
            assert_eq!((cdf[0], cdf[n]), (0.0, 1.0), "n {n}");
            let mut running = 0.0;
            for (i, &w) in weights.iter().enumerate() {
                running += w;
                assert!(cdf[i + 1] >= cdf[i], "n {n}: not monotone at {i}");
                if i + 1 < n {
                    let want = running / serial;
                    assert!((cdf[i + 1] - want).abs() <= 1e-12, "n {n}: cdf[{}] {} vs {want}", i + 1, cdf[i + 1]);
                }
            }
            // Every bin's width is its weight's share to a few ulps of 1 (the CDF's spacing near
            // its top), the sun's and the sky's alike; zero weights stay zero-width.
            for (i, &w) in weights.iter().enumerate() {
                let width = cdf[i + 1] - cdf[i];
                assert!((width - w / serial).abs() <= 4.0 * f64::EPSILON, "n {n}: bin {i}: {width} vs {}", w / serial);
                if w == 0.0 && i + 1 < n {
                    assert_eq!(width, 0.0, "n {n}: bin {i}");
                }
            }
        }
        // An all-zero row is uniform.
        let mut cdf = vec![0.0; 6];
        assert_eq!(prefix_to_cdf(&mut cdf), 0.0);
        assert_eq!(cdf, vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
    }
}
