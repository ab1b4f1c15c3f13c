//! Walker/Vose alias tables: O(1) sampling of a discrete distribution.
//!
//! Built with Vose's stable method (small/large work lists) in f64. Each bin holds the
//! probability of keeping itself and the index of its alias. The table samples exactly the
//! distribution `weights / sum`; a zero sum gives the uniform distribution.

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
        let n = weights.len();
        assert!(n > 0 && n <= u32::MAX as usize, "alias table size");
        let clean = |w: f32| if w.is_finite() && w > 0.0 { w as f64 } else { 0.0 };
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

    /// Draw a bin; returns it and a fresh uniform number in `[0, 1)` left over from `u`.
    #[inline]
    pub fn sample(&self, u: f64) -> (usize, f64) {
        let n = self.bins.len();
        let scaled = u.clamp(0.0, super::distribution::ONE_MINUS_EPSILON) * n as f64;
        let i = (scaled as usize).min(n - 1);
        let frac = scaled - i as f64;
        let bin = self.bins[i];
        let keep = bin.keep as f64;
        if frac < keep {
            (i, (frac / keep).min(super::distribution::ONE_MINUS_EPSILON))
        } else {
            let rest = 1.0 - keep;
            let remapped = if rest > 0.0 { (frac - keep) / rest } else { 0.5 };
            (bin.alias as usize, remapped.clamp(0.0, super::distribution::ONE_MINUS_EPSILON))
        }
    }
}
