//! Walker/Vose alias tables: O(1) sampling of a discrete distribution.
//!
//! Built with Vose's stable method (small/large work lists) in f64. Each bin holds the
//! probability of keeping itself and the index of its alias. The table samples exactly the
//! distribution `weights / sum`; a zero sum gives the uniform distribution. [`AliasTable2D`]
//! samples image grids with a table over rows and one per row.

/// One alias-table bin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AliasBin {
    /// Probability of keeping this bin rather than jumping to `alias` (f32 keeps the table at
    /// 8 bytes a bin; the construction itself runs in f64).
    pub keep: f32,
    pub alias: u32,
}

/// An alias table over `n` bins.
#[derive(Clone, Debug)]
pub struct AliasTable {
    bins: Vec<AliasBin>,
    /// Normalized bin probabilities (for `pmf`).
    pmf: Vec<f32>,
    sum: f64,
}

impl AliasTable {
    /// Build from non-negative weights (others count as 0). Panics on more than `u32::MAX` bins.
    pub fn new(weights: &[f32]) -> Self {
        let w: Vec<f64> = weights.iter().map(|&w| w as f64).collect();
        Self::from_f64(&w)
    }

    /// Build from f64 weights (non-finite or negative count as 0).
    pub fn from_f64(weights: &[f64]) -> Self {
        let n = weights.len();
        assert!(n > 0 && n <= u32::MAX as usize, "alias table size");
        let clean = |w: f64| if w.is_finite() && w > 0.0 { w } else { 0.0 };
        let sum: f64 = weights.iter().map(|&w| clean(w)).sum();
        if !(sum > 0.0 && sum.is_finite()) {
            let bins = (0..n).map(|i| AliasBin { keep: 1.0, alias: i as u32 }).collect();
            return Self { bins, pmf: vec![1.0 / n as f32; n], sum: 0.0 };
        }
        let scale = n as f64 / sum;
        let mut scaled: Vec<f64> = weights.iter().map(|&w| clean(w) * scale).collect();
        let pmf = weights.iter().map(|&w| (clean(w) / sum) as f32).collect();
        let mut small: Vec<u32> = Vec::new();
        let mut large: Vec<u32> = Vec::new();
        for (i, &p) in scaled.iter().enumerate() {
            if p < 1.0 {
                small.push(i as u32);
            } else {
                large.push(i as u32);
            }
        }
        let mut bins = vec![AliasBin::default(); n];
        while let (Some(&s), Some(&l)) = (small.last(), large.last()) {
            small.pop();
            large.pop();
            bins[s as usize] = AliasBin { keep: scaled[s as usize] as f32, alias: l };
            scaled[l as usize] = (scaled[l as usize] + scaled[s as usize]) - 1.0;
            if scaled[l as usize] < 1.0 {
                small.push(l);
            } else {
                large.push(l);
            }
        }
        // What is left has probability 1 up to rounding.
        for i in large.into_iter().chain(small) {
            bins[i as usize] = AliasBin { keep: 1.0, alias: i };
        }
        Self { bins, pmf, sum }
    }

    pub fn len(&self) -> usize {
        self.bins.len()
    }

    pub fn is_empty(&self) -> bool {
        self.bins.is_empty()
    }

    pub fn sum(&self) -> f64 {
        self.sum
    }

    pub fn is_degenerate(&self) -> bool {
        self.sum <= 0.0
    }

    #[inline]
    pub fn pmf(&self, i: usize) -> f32 {
        self.pmf[i]
    }

    /// Bin `i`: `(keep, alias)`.
    pub fn bin(&self, i: usize) -> (f32, u32) {
        (self.bins[i].keep, self.bins[i].alias)
    }

    /// Draw a bin; returns it and a fresh uniform number in `[0, 1)` left over from `u`.
    #[inline]
    pub fn sample(&self, u: f64) -> (usize, f64) {
        draw(&self.bins, u)
    }
}

/// One draw from the alias bins of a table (or of one row of a flat array of them): the bin
/// and a fresh uniform number in `[0, 1)` left over from `u`.
#[inline]
pub(crate) fn draw(bins: &[AliasBin], u: f64) -> (usize, f64) {
    let (i, frac) = bin_of(bins.len(), u);
    draw_bin(bins, i, frac)
}

/// [`draw`]'s first half: the bin `u` falls in among `n` and where in it (`[0, 1)`).
#[inline]
pub(crate) fn bin_of(n: usize, u: f64) -> (usize, f64) {
    let scaled = u.clamp(0.0, super::distribution::ONE_MINUS_EPSILON) * n as f64;
    let i = (scaled as usize).min(n - 1);
    (i, scaled - i as f64)
}

/// [`draw`]'s second half: bin `i`'s outcome at `frac`.
#[inline]
pub(crate) fn draw_bin(bins: &[AliasBin], i: usize, frac: f64) -> (usize, f64) {
    let bin = bins[i];
    let keep = bin.keep as f64;
    if frac < keep {
        (i, (frac / keep).min(super::distribution::ONE_MINUS_EPSILON))
    } else {
        let rest = 1.0 - keep;
        let remapped = if rest > 0.0 { (frac - keep) / rest } else { 0.5 };
        (bin.alias as usize, remapped.clamp(0.0, super::distribution::ONE_MINUS_EPSILON))
    }
}

/// A row of a [`AliasTable2D`]: the alias bin plus the weights of both texels it can yield,
/// packed in 16 bytes so that a draw touches one cache line.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct PackedBin {
    pub keep: f32,
    pub alias: u32,
    pub weight: f32,
    pub alias_weight: f32,
}

/// Two-level alias sampling over a `width x height` grid: an alias table over rows (weights
/// `row_sum(y) * row_scale(y)`), then one alias table per row, all built in parallel. Draws are
/// O(1) with one cache miss; texel probability is `weight * row_scale / total`.
#[derive(Clone, Debug)]
pub struct AliasTable2D {
    width: usize,
    height: usize,
    bins: Vec<PackedBin>,
    row_scale: Vec<f64>,
    marginal: AliasTable,
    total: f64,
}

impl AliasTable2D {
    /// Build from row-major weights (non-finite or negative count as 0) and a per-row factor.
    pub fn new(weights: &[f32], width: usize, height: usize, row_scale: impl Fn(usize) -> f64) -> Self {
        use rayon::prelude::*;
        assert!(width > 0 && height > 0 && weights.len() == width * height && width <= u32::MAX as usize);
        let clean = |w: f32| if w.is_finite() && w > 0.0 { w } else { 0.0 };
        let mut bins = crate::alloc::filled_vec(width * height, PackedBin::default());
        let mut row_sums = vec![0.0f64; height];
        bins.par_chunks_mut(width).zip(weights.par_chunks(width)).zip(row_sums.par_iter_mut()).for_each_init(
            || (Vec::with_capacity(width), Vec::with_capacity(width), Vec::with_capacity(width)),
            |(scaled, small, large), ((row, w), sum)| {
                *sum = w.iter().map(|&x| clean(x) as f64).sum();
                build_row(row, w, *sum, scaled, small, large, clean);
            },
        );
        let row_scale: Vec<f64> = (0..height).map(|y| row_scale(y).max(0.0)).collect();
        let row_weights: Vec<f64> = row_sums.iter().zip(&row_scale).map(|(s, k)| s * k).collect();
        let total: f64 = row_weights.iter().sum();
        let marginal = AliasTable::from_f64(&row_weights);
        Self {
            width,
            height,
            bins,
            row_scale,
            marginal,
            total: if total > 0.0 && total.is_finite() { total } else { 0.0 },
        }
    }

    pub fn sum(&self) -> f64 {
        self.total
    }

    pub fn is_degenerate(&self) -> bool {
        self.total <= 0.0
    }

    /// Probability of texel `(x, y)`.
    #[inline]
    pub fn pmf(&self, x: usize, y: usize) -> f32 {
        if self.total <= 0.0 {
            return 1.0 / (self.width * self.height) as f32;
        }
        (self.bins[y * self.width + x].weight as f64 * self.row_scale[y] / self.total) as f32
    }

    /// Weight of texel `(x, y)` as the table holds it (sanitized).
    #[inline]
    pub fn weight(&self, x: usize, y: usize) -> f32 {
        self.bins[y * self.width + x].weight
    }

    /// Probability of row `y` per unit of weight: a texel's probability is
    /// `weight * row_probability_per_weight(y)` (0 for a table without weight).
    #[inline]
    pub fn row_probability_per_weight(&self, y: usize) -> f64 {
        if self.total > 0.0 {
            self.row_scale[y] / self.total
        } else {
            0.0
        }
    }

    /// The packed bins, row-major (for batch draws that prefetch them).
    #[inline]
    pub(crate) fn bins(&self) -> &[PackedBin] {
        &self.bins
    }

    /// Draw a row: `(y, fresh uniform)`.
    #[inline]
    pub(crate) fn sample_row(&self, u: f64) -> (usize, f64) {
        self.marginal.sample(u)
    }

    /// Draw a texel in row `y` with `u`: `(x, weight, fresh uniform)`.
    #[inline]
    pub(crate) fn sample_in_row(&self, y: usize, u: f64) -> (usize, f32, f64) {
        let scaled = u.clamp(0.0, ONE_MINUS_EPSILON) * self.width as f64;
        let i = (scaled as usize).min(self.width - 1);
        let frac = scaled - i as f64;
        let bin = self.bins[y * self.width + i];
        let keep = bin.keep as f64;
        let (x, weight, fx) = if frac < keep {
            (i, bin.weight, frac / keep)
        } else {
            let rest = 1.0 - keep;
            (bin.alias as usize, bin.alias_weight, if rest > 0.0 { (frac - keep) / rest } else { 0.5 })
        };
        (x, weight, fx.clamp(0.0, ONE_MINUS_EPSILON))
    }

    /// Draw a texel; returns `(x, y, pmf, fresh uniforms for inside the texel)`.
    #[inline]
    pub fn sample(&self, u: [f64; 2]) -> (usize, usize, f32, [f64; 2]) {
        let (y, rem_y) = self.sample_row(u[1]);
        let (x, weight, fx) = self.sample_in_row(y, u[0]);
        let pmf = if self.total > 0.0 {
            (weight as f64 * self.row_scale[y] / self.total) as f32
        } else {
            1.0 / (self.width * self.height) as f32
        };
        (x, y, pmf, [fx, rem_y])
    }
}

use super::distribution::ONE_MINUS_EPSILON;

/// Vose's method for one row, into packed bins.
fn build_row(
    row: &mut [PackedBin],
    w: &[f32],
    sum: f64,
    scaled: &mut Vec<f64>,
    small: &mut Vec<u32>,
    large: &mut Vec<u32>,
    clean: impl Fn(f32) -> f32,
) {
    let n = w.len();
    if sum <= 0.0 || !sum.is_finite() {
        for (i, b) in row.iter_mut().enumerate() {
            *b = PackedBin { keep: 1.0, alias: i as u32, weight: 0.0, alias_weight: 0.0 };
        }
        return;
    }
    scaled.clear();
    small.clear();
    large.clear();
    let k = n as f64 / sum;
    scaled.extend(w.iter().map(|&x| clean(x) as f64 * k));
    for (i, &p) in scaled.iter().enumerate() {
        if p < 1.0 {
            small.push(i as u32);
        } else {
            large.push(i as u32);
        }
    }
    for (i, b) in row.iter_mut().enumerate() {
        b.weight = clean(w[i]);
    }
    while let (Some(&s), Some(&l)) = (small.last(), large.last()) {
        small.pop();
        large.pop();
        row[s as usize].keep = scaled[s as usize] as f32;
        row[s as usize].alias = l;
        row[s as usize].alias_weight = clean(w[l as usize]);
        scaled[l as usize] = (scaled[l as usize] + scaled[s as usize]) - 1.0;
        if scaled[l as usize] < 1.0 {
            small.push(l);
        } else {
            large.push(l);
        }
    }
    for &i in large.iter().chain(small.iter()) {
        let b = &mut row[i as usize];
        b.keep = 1.0;
        b.alias = i;
        b.alias_weight = b.weight;
    }
}
