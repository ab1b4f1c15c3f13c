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

/// `guide[k]` = the largest bin `i < n` with `cdf[i] * G < k` (0 if none), and
/// `guide[G] = n - 1`. A draw looks in bucket `k = floor(u * G)` (both products rounded as
/// f64 rounds them, which never reverses an order), so `u`'s bin lies in
/// `guide[k]..=guide[k + 1]`: a bin below `guide[k]` starts below `u`, and one above
/// `guide[k + 1]` starts above it. A product per CDF entry instead of a division per entry of
/// the guide: at one guide entry per block of an 8K map, the divisions were a fifth of the
/// build.
pub(crate) fn fill_guide(cdf: &[f64], guide: &mut [u32]) {
    let n = cdf.len() - 1;
    let g = guide.len() - 1;
    let scale = g as f64;
    let mut i = 0usize;
    for (k, slot) in guide[..g].iter_mut().enumerate() {
        while i + 1 < n && cdf[i + 1] * scale < k as f64 {
            i += 1;
        }
        *slot = i as u32;
    }
    guide[g] = (n - 1) as u32;
}

/// The guide bucket of `u` for a guide of `guide_len` entries: `floor(u * G)`, the product
/// [`fill_guide`]'s brackets are made for.
#[inline(always)]
pub(crate) fn guide_bucket(u: f64, guide_len: usize) -> usize {
    let g = guide_len - 1;
    ((u * g as f64) as usize).min(g - 1)
}

/// Largest `i` in `lo..=hi` with `cdf[i] <= u`, given `cdf[lo] <= u` (zero-width bins are
/// skipped).
#[inline(always)]
pub(crate) fn search_bracket(cdf: &[f64], lo: usize, hi: usize, u: f64) -> usize {
    lo + cdf[lo + 1..=hi].partition_point(|&c| c <= u)
}

/// Largest `i < n` with `cdf[i] <= u` (so zero-width bins are skipped), using the guide.
#[inline]
pub(crate) fn guided_search(cdf: &[f64], guide: &[u32], u: f64) -> usize {
    let k = guide_bucket(u, guide.len());
    search_bracket(cdf, guide[k] as usize, guide[k + 1] as usize, u)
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

/// Texels in a block of a row: the CDF is kept in f64 at block starts, the texels within a
/// block are found by summing its f32 weights in f64. Four keeps that sum three additions long
/// (a draw's latency) and the block CDF at 2 bytes a texel.
pub(crate) const BLOCK_TEXELS: usize = 4;

/// Guide entries of a row of `blocks` blocks: one a block. (One per four blocks left draws on
/// rows with a sun a long search over the sky's blocks: 8K draws 0.7x as fast.)
fn block_guide_len(blocks: usize) -> usize {
    blocks + 1
}

/// Blocks in a row of `width` texels.
#[inline]
fn row_blocks(width: usize) -> usize {
    width.div_ceil(BLOCK_TEXELS)
}

/// A block's weights as f64, zero-padded to [`BLOCK_TEXELS`] (zeros change no sum and are
/// never drawn).
#[inline(always)]
fn padded(block: &[f32]) -> [f64; BLOCK_TEXELS] {
    match <[f32; BLOCK_TEXELS]>::try_from(block) {
        Ok(full) => full.map(|v| v as f64),
        Err(_) => {
            let mut w = [0.0f64; BLOCK_TEXELS];
            for (slot, &v) in w.iter_mut().zip(block) {
                *slot = v as f64;
            }
            w
        }
    }
}

/// The running sums of a block's weights before each texel (`[0, a, a + b, (a + b) + c]`)
/// and the block's total, in f64. The one arithmetic for these sums: the block CDF's steps, a
/// draw's search and its inversion all use it, so they agree bit for bit.
#[inline(always)]
fn block_prefix_sums(w: &[f64; BLOCK_TEXELS]) -> ([f64; BLOCK_TEXELS], f64) {
    let a = w[0];
    let b = a + w[1];
    let c = b + w[2];
    ([0.0, a, b, c], c + w[3])
}

/// The texel of a block that a point `t` of the block's weight (`0 <= t`, in weight units from
/// the block's start) falls in: the last texel of positive weight whose running sum (as
/// [`block_prefix_sums`] computes it) is at most `t`; with that running sum.
///
/// The running sums never decrease and a texel of weight 0 starts where the next one does, so
/// of the texels whose sum is at most `t` (a prefix, counted without branches) the last has
/// positive weight unless the prefix runs into the block's zero tail, where the last positive
/// one before it is the texel.
#[inline(always)]
fn pick_in_block(block: &[f32], t: f64) -> (usize, f64) {
    let w = padded(block);
    let (acc, _) = block_prefix_sums(&w);
    let pick = (acc[1] <= t) as usize + (acc[2] <= t) as usize + (acc[3] <= t) as usize;
    if w[pick] > 0.0 {
        return (pick, acc[pick]);
    }
    let pick = (0..pick).rev().find(|&j| w[j] > 0.0).unwrap_or(0);
    (pick, acc[pick])
}

/// Turn a row's sanitized weights into its normalized CDF at block starts (`cdf.len()` =
/// blocks + 1, `cdf[0] = 0`, last = 1); returns the weights' f64 sum and the factor that
/// normalizes them. A row whose weights sum to zero becomes uniform: its weights are set to 1
/// (the returned sum stays 0, so the marginal never picks it unless every row is empty).
fn block_prefix(weights: &mut [f32], cdf: &mut [f64]) -> (f64, f64) {
    let width = weights.len();
    let blocks = cdf.len() - 1;
    cdf[0] = 0.0;
    let mut acc = 0.0f64;
    for (slot, block) in cdf[1..].iter_mut().zip(weights.chunks(BLOCK_TEXELS)) {
        acc += block_prefix_sums(&padded(block)).1;
        *slot = acc;
    }
    if !(acc > 0.0 && acc.is_finite()) {
        weights.fill(1.0);
        for (b, c) in cdf.iter_mut().enumerate() {
            *c = (b * BLOCK_TEXELS).min(width) as f64 / width as f64;
        }
        return (0.0, 1.0 / width as f64);
    }
    let inv = 1.0 / acc;
    for c in &mut cdf[1..blocks] {
        *c *= inv;
    }
    cdf[blocks] = 1.0;
    (acc, inv)
}

/// A piecewise-constant density over `[0,1)^2`: a marginal over rows (v) and a conditional
/// per row (u). Row-major weights, row 0 at `v = 0`.
///
/// A row keeps its f32 weights as they are, an f64 CDF at the start of each block of
/// [`BLOCK_TEXELS`] texels and a guide table into the blocks; a draw finds the block in the
/// CDF (as a full CDF would be searched) and the texel by summing the block's weights in f64.
/// That is 7 bytes a texel (weights 4, block CDF 2, guide 1) against 9 for an f64 CDF of every
/// texel with its guide (an 8K map: 235 MB instead of 302 MB to write at build), a texel's
/// density is one f32 read, and the sums stay f64, so a sky texel beside a 10^9 sun keeps its share (about 10^-13 of the
/// row) as a full f64 CDF would.
///
/// A texel's conditional probability is its weight over its row's f64 sum; a draw picks it for
/// a range of `u` of that width up to f64 rounding of the running sums (relative 1e-16), never
/// a texel of weight 0.
#[derive(Clone, Debug)]
pub struct Distribution2D {
    width: usize,
    height: usize,
    /// Sanitized weights, `width` a row (a row that sums to zero holds ones: uniform).
    weights: Vec<f32>,
    /// Blocks a row.
    blocks: usize,
    /// Each row's normalized CDF at its block starts, `blocks + 1` entries a row.
    block_cdf: Vec<f64>,
    /// Guide tables into the blocks, `block_guide_len(blocks)` entries a row.
    guide: Vec<u32>,
    /// Each row's `1 / sum of weights` (f64).
    inv_row_sum: Vec<f64>,
    /// Each row's sum of weights (f64; the row's width for a row of ones).
    row_sum: Vec<f64>,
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
    /// The texel's conditional probability in its row (`pmf = row pmf x conditional`).
    pub conditional: f64,
    /// The texel's weight in the table (a row of ones for a row that sums to zero).
    pub weight: f32,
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
        let (d, _) = Self::from_rows(
            width,
            height,
            |y, weights| {
                for (x, slot) in weights.iter_mut().enumerate() {
                    *slot = clean_weight(weight(x, y));
                }
            },
            row_scale,
        );
        d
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
                    *slot = clean_weight(f);
                }
            },
            row_scale,
        );
        d
    }

    /// Build row by row: `fill(y, weights)` writes row `y`'s sanitized weights (`width` of
    /// them) straight into the table's storage and may return what it learned of the row; the
    /// row's block CDF and guide are made right after, while it is in cache, so the whole build
    /// is one pass over memory. Rows run in parallel.
    pub fn from_rows<R: Send>(
        width: usize,
        height: usize,
        fill: impl Fn(usize, &mut [f32]) -> R + Sync,
        row_scale: impl Fn(usize) -> f64,
    ) -> (Self, Vec<R>) {
        assert!(width > 0 && height > 0, "a distribution needs at least one texel");
        let blocks = row_blocks(width);
        let gl = block_guide_len(blocks);
        // Fresh zero pages: writing zeros first would be a second pass over hundreds of MB for
        // an 8K map.
        let mut weights: Vec<f32> = crate::alloc::zeroed_vec(width * height);
        let mut block_cdf: Vec<f64> = crate::alloc::zeroed_vec((blocks + 1) * height);
        let mut guide: Vec<u32> = crate::alloc::zeroed_vec(gl * height);
        let mut sums = vec![(0.0f64, 0.0f64); height];
        let learned: Vec<R> = weights
            .par_chunks_mut(width)
            .zip(block_cdf.par_chunks_mut(blocks + 1))
            .zip(guide.par_chunks_mut(gl))
            .zip(sums.par_iter_mut())
            .enumerate()
            .map(|(y, (((w, c), g), s))| {
                let r = fill(y, w);
                *s = block_prefix(w, c);
                fill_guide(c, g);
                r
            })
            .collect();
        let scaled: Vec<f64> = sums.iter().enumerate().map(|(y, s)| s.0 * row_scale(y).max(0.0)).collect();
        let marginal = Distribution1D::from_f64(&scaled);
        let inv_row_sum = sums.iter().map(|s| s.1).collect();
        let row_sum = sums.iter().map(|s| if s.0 > 0.0 { s.0 } else { width as f64 }).collect();
        (Self { width, height, weights, blocks, block_cdf, guide, inv_row_sum, row_sum, marginal }, learned)
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    /// Sum of the row-scaled weights.
    pub fn sum(&self) -> f64 {
        self.marginal.sum
    }
    pub fn is_degenerate(&self) -> bool {
        self.marginal.sum <= 0.0
    }

    /// Bytes the tables hold.
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(&self.weights[..])
            + std::mem::size_of_val(&self.block_cdf[..])
            + std::mem::size_of_val(&self.guide[..])
            + std::mem::size_of_val(&self.inv_row_sum[..])
            + std::mem::size_of_val(&self.row_sum[..])
            + self.marginal.cdf.len() * 8
            + self.marginal.guide.len() * 4
    }

    /// The weights, row-major, `width` a row (a row that sums to zero holds ones).
    #[inline]
    pub(crate) fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// Probability of row `y` (the marginal's step).
    #[inline]
    pub(crate) fn row_pmf(&self, y: usize) -> f64 {
        self.marginal.pmf_f64(y)
    }

    /// Texel `x`'s weight in row `y` (ones in a row that sums to zero).
    #[inline]
    pub(crate) fn weight(&self, x: usize, y: usize) -> f32 {
        self.weights[y * self.width + x]
    }

    /// `1 / sum of weights` of row `y`.
    #[inline]
    pub(crate) fn inv_row_sum(&self, y: usize) -> f64 {
        self.inv_row_sum[y]
    }

    /// Texel `x`'s conditional probability in row `y`: its weight over the row's sum.
    #[inline]
    pub(crate) fn conditional(&self, x: usize, y: usize) -> f64 {
        self.weight(x, y) as f64 * self.inv_row_sum[y]
    }

    #[inline]
    fn row_block_cdf(&self, y: usize) -> &[f64] {
        &self.block_cdf[y * (self.blocks + 1)..(y + 1) * (self.blocks + 1)]
    }

    #[inline]
    fn row_guide(&self, y: usize) -> &[u32] {
        let gl = block_guide_len(self.blocks);
        &self.guide[y * gl..(y + 1) * gl]
    }

    /// Prefetch the weights of blocks `b..b + 4` of row `y` (16 texels; the lines at both ends,
    /// as the allocation need not start on a cache line).
    #[inline(always)]
    fn prefetch_weights_from(&self, y: usize, b: usize) {
        let row = &self.weights[y * self.width..(y + 1) * self.width];
        let x0 = (b * BLOCK_TEXELS).min(self.width - 1);
        super::batch::prefetch_line(&row[x0]);
        super::batch::prefetch_line(&row[(x0 + 4 * BLOCK_TEXELS - 1).min(self.width - 1)]);
    }

    /// The weights of block `b` of row `y`, and its first texel.
    #[inline]
    fn block(&self, y: usize, b: usize) -> (&[f32], usize) {
        let x0 = b * BLOCK_TEXELS;
        let row = &self.weights[y * self.width..(y + 1) * self.width];
        (&row[x0..(x0 + BLOCK_TEXELS).min(self.width)], x0)
    }

    /// Where texel `x` of row `y` starts in the row's CDF (the sum a draw compares `u` with).
    #[inline]
    fn texel_cdf_start(&self, x: usize, y: usize) -> f64 {
        let b = x / BLOCK_TEXELS;
        let (block, x0) = self.block(y, b);
        let (acc, _) = block_prefix_sums(&padded(block));
        self.row_block_cdf(y)[b] + acc[x - x0] * self.inv_row_sum[y]
    }

    /// Probability of texel `(x, y)`: the marginal's step times the conditional.
    #[inline]
    pub fn pmf(&self, x: usize, y: usize) -> f32 {
        (self.marginal.pmf_f64(y) * self.conditional(x, y)) as f32
    }

    /// The draw of row `y` (at `remapped` within it) at `uc`, once its block `b` is known.
    #[inline(always)]
    fn texel_sample(&self, y: usize, remapped: f64, uc: f64, b: usize) -> TexelSample {
        let start = self.row_block_cdf(y)[b];
        let inv = self.inv_row_sum[y];
        let (block, x0) = self.block(y, b);
        let (pick, acc) = pick_in_block(block, (uc - start) * self.row_sum[y]);
        let (lo, width) = (start + acc * inv, block[pick] as f64 * inv);
        let fx = if width > 0.0 { ((uc - lo) / width).clamp(0.0, ONE_MINUS_EPSILON) } else { 0.5 };
        let pmf = (self.marginal.pmf_f64(y) * width) as f32;
        TexelSample { x: x0 + pick, y, pmf, conditional: width, weight: block[pick], frac: [fx, remapped] }
    }

    /// Draw a texel with `u = [u_for_x, u_for_y]`.
    #[inline]
    pub fn sample_texel(&self, u: [f64; 2]) -> TexelSample {
        let row = self.marginal.sample_discrete(u[1]);
        let y = row.index;
        let uc = u[0].clamp(0.0, ONE_MINUS_EPSILON);
        let guide = self.row_guide(y);
        let k = guide_bucket(uc, guide.len());
        let (lo, hi) = (guide[k] as usize, guide[k + 1] as usize);
        // The block is at or a little after the guide's: its weights load while the block CDF
        // is searched, instead of after.
        self.prefetch_weights_from(y, lo);
        let b = search_bracket(self.row_block_cdf(y), lo, hi, uc);
        self.texel_sample(y, row.remapped, uc, b)
    }

    /// [`Self::sample_texel`] for a block of `u = (u0[i], u1[i])`, lane for lane the same; the
    /// dependent reads of a draw (marginal, guide, block CDF, weights) go stage by stage over
    /// the lanes, each stage prefetching what the next one reads.
    pub(crate) fn sample_texels(&self, u0: &[f64], u1: &[f64], out: &mut [TexelSample]) {
        const B: usize = super::batch::BLOCK;
        let n = out.len();
        assert!(n <= B && u0.len() == n && u1.len() == n);
        let gl = block_guide_len(self.blocks);
        let stride = self.blocks + 1;
        let mut rows = [(0usize, 0.0f64, 0.0f64); B];
        let mut at = [0usize; B];
        for i in 0..n {
            let row = self.marginal.sample_discrete(u1[i]);
            let uc = u0[i].clamp(0.0, ONE_MINUS_EPSILON);
            rows[i] = (row.index, row.remapped, uc);
            at[i] = row.index * gl + guide_bucket(uc, gl);
            super::batch::prefetch_line(&self.guide[at[i]]);
        }
        let mut range = [(0usize, 0usize); B];
        for i in 0..n {
            range[i] = (self.guide[at[i]] as usize, self.guide[at[i] + 1] as usize);
            super::batch::prefetch_line(&self.block_cdf[rows[i].0 * stride + range[i].0]);
        }
        let mut block = [0usize; B];
        for i in 0..n {
            let (y, _, uc) = rows[i];
            let (lo, hi) = range[i];
            block[i] = search_bracket(self.row_block_cdf(y), lo, hi, uc);
            super::batch::prefetch_line(&self.weights[y * self.width + block[i] * BLOCK_TEXELS]);
        }
        for i in 0..n {
            let (y, remapped, uc) = rows[i];
            out[i] = self.texel_sample(y, remapped, uc, block[i]);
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
        let ux = self.texel_cdf_start(x, y) + frac[0].clamp(0.0, 1.0) * self.conditional(x, y);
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

    /// Marsaglia's xorshift64 from `state`: the tests' fixed-seed bit source.
    fn xorshift(mut state: u64) -> impl FnMut() -> u64 {
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        }
    }

    /// Uniform f64 in `[0, 1)` from the top 53 bits.
    fn uniform_f64(seed: u64) -> impl FnMut() -> f64 {
        let mut bits = xorshift(seed);
        move || (bits() >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn the_four_chain_prefix_is_a_normalised_monotone_cdf_close_to_the_serial_sum() {
        let mut uniform = uniform_f64(0x2545_f491_4f6c_dd1d);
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

    /// Rows that stress the block CDF: widths around the block size, zero runs and a zero
    /// tail, a 1e9 sun beside sky texels, denormal weights, an all-zero row.
    fn stiff_rows() -> Vec<Vec<f32>> {
        let mut bits = xorshift(0x9e37_79b9_7f4a_7c15);
        let mut uniform = move || (bits() >> 40) as f32 / (1u32 << 24) as f32;
        let mut rows: Vec<Vec<f32>> = [1, 3, 15, 16, 17, 31, 32, 33, 100, 1000]
            .iter()
            .map(|&n| (0..n).map(|_| uniform() + 0.01).collect())
            .collect();
        let mut sun = vec![1.0f32; 1000];
        sun[300] = 1e9;
        rows.push(sun);
        let mut runs: Vec<f32> = (0..70).map(|i| if (i / 5) % 3 == 0 { 0.0 } else { 1.0 + i as f32 }).collect();
        runs.extend([0.0; 21]);
        rows.push(runs);
        rows.push(vec![0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 5.0]);
        rows.push((0..40).map(|i| if i % 7 == 0 { f32::from_bits(1) } else { 0.0 }).collect());
        rows.push(vec![0.0; 19]);
        rows
    }

    #[test]
    fn a_block_pick_is_never_a_texel_of_weight_zero() {
        // (weights, t, texel): leading zeros, a zero inside, t at and past the block's total
        // (where rounding of the running sums can put a draw), a short block, no weight at all.
        let cases: [(&[f32], f64, usize); 9] = [
            (&[0.0, 0.0, 5.0, 0.0], 0.0, 2),
            (&[0.0, 0.0, 5.0, 0.0], 4.9, 2),
            (&[2.0, 0.0, 0.0, 0.0], 2.0, 0),
            (&[2.0, 0.0, 0.0, 0.0], 7.0, 0),
            (&[0.0, 3.0, 0.0, 1.0], 3.0, 3),
            (&[0.0, 3.0, 0.0, 0.0], 3.5, 1),
            (&[1.0, 1.0, 1.0, 1.0], 2.5, 2),
            (&[1.0, 0.0], 1.5, 0),
            (&[0.0, 0.0, 0.0, 0.0], 0.0, 0),
        ];
        for (weights, t, want) in cases {
            let (pick, acc) = pick_in_block(weights, t);
            assert_eq!(pick, want, "{weights:?} at {t}");
            let sums = block_prefix_sums(&padded(weights)).0;
            assert_eq!(acc, sums[pick], "{weights:?} at {t}: the running sum before the texel");
        }
    }

    #[test]
    fn block_cdf_draws_match_the_serial_f64_cdf_and_invert_to_their_u() {
        for weights in stiff_rows() {
            let n = weights.len();
            let d = Distribution2D::new(&weights, n, 1);
            let serial_sum: f64 = weights.iter().map(|&w| w as f64).sum();
            let zero_row = serial_sum == 0.0;
            // The conditional is the weight's share, 1/n for an all-zero row; they sum to 1.
            let total: f64 = (0..n).map(|x| d.conditional(x, 0)).sum();
            assert!((total - 1.0).abs() <= 1e-12, "n {n}: conditionals sum to {total}");
            for (x, &w) in weights.iter().enumerate() {
                let want = if zero_row { 1.0 / n as f64 } else { w as f64 / serial_sum };
                assert!((d.conditional(x, 0) - want).abs() <= 1e-13 * want, "n {n}: texel {x}");
            }
            // The serial f64 CDF, for the texel each u should land in.
            let mut cdf = vec![0.0f64; n + 1];
            for x in 0..n {
                cdf[x + 1] = cdf[x] + if zero_row { 1.0 } else { weights[x] as f64 };
            }
            let top = cdf[n];
            cdf.iter_mut().for_each(|c| *c /= top);
            let mut hits = vec![0usize; n];
            for k in 0..20_000 {
                let u = (k as f64 + 0.5) / 20_000.0;
                let t = d.sample_texel([u, 0.5]);
                let x = t.x;
                hits[x] += 1;
                assert!(zero_row || weights[x] > 0.0, "n {n}: drew texel {x} of weight 0 at u {u}");
                // The serial CDF's texel, unless u is within rounding of a boundary.
                let serial = cdf[1..].partition_point(|&c| c <= u).min(n - 1);
                if serial != x {
                    let gap = (u - cdf[serial.max(x)]).abs();
                    assert!(gap <= 1e-12, "n {n}: u {u} drew {x}, the serial CDF {serial} ({gap})");
                }
                assert!((0.0..1.0).contains(&t.frac[0]), "n {n}: frac {}", t.frac[0]);
                assert_eq!(t.conditional, d.conditional(x, 0), "n {n}: texel {x}");
                let back = d.invert_texel(x, 0, t.frac)[0];
                assert!((back - u).abs() <= 1e-12, "n {n}: u {u} -> texel {x} -> {back}");
            }
            // Every texel of a usable share was drawn about as often as its share says.
            for x in 0..n {
                let share = cdf[x + 1] - cdf[x];
                if share > 1e-3 {
                    let f = hits[x] as f64 / 20_000.0;
                    assert!((f - share).abs() <= 1e-4 + 1.0 / 20_000.0, "n {n}: texel {x} drawn {f} vs {share}");
                }
            }
        }
    }

    #[test]
    fn batch_block_draws_equal_the_scalar_draws_over_many_rows() {
        // Rows of every stiff kind stacked in one map (padded with their own repetition), drawn
        // through the staged batch and one at a time.
        let width = 257;
        let rows = stiff_rows();
        let height = rows.len();
        let weights: Vec<f32> = rows.iter().flat_map(|r| (0..width).map(move |x| r[x % r.len()])).collect();
        let d = Distribution2D::new(&weights, width, height);
        let b = super::super::batch::BLOCK;
        let mut uniform = uniform_f64(0x2545_f491_4f6c_dd1d);
        for _ in 0..4 {
            let u0: Vec<f64> = (0..b).map(|_| uniform()).collect();
            let u1: Vec<f64> = (0..b).map(|_| uniform()).collect();
            let mut out = vec![TexelSample { x: 0, y: 0, pmf: 0.0, conditional: 0.0, weight: 0.0, frac: [0.0; 2] }; b];
            d.sample_texels(&u0, &u1, &mut out);
            for i in 0..b {
                assert_eq!(out[i], d.sample_texel([u0[i], u1[i]]), "lane {i}");
            }
        }
    }
}
