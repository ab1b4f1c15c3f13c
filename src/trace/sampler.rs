//! Where a path's random numbers come from: the pixel's independent stream, or an
//! Owen-scrambled Sobol' sequence per pixel.
//!
//! A path asks for its numbers by *slot*: the camera jitter, and at each path vertex the BSDF
//! sample, the light sample (one slot per RIS candidate) and one slot per sun
//! ([`Slot`]). Under [`SamplerKind::Sobol`] each (vertex, slot) pair is its own 2D
//! Owen-scrambled Sobol' sequence over the pixel's samples (the first two Sobol' dimensions, a
//! (0,2)-sequence, with the index shuffled and the bits scrambled by a seed hashed from the
//! render seed, the pixel, the vertex and the slot: Burley 2020's "padded" Sobol'), so
//! sample `i` of a pixel and sample `j != i` are stratified against each other in every
//! decision while different decisions are independent. Each point is uniform on the unit
//! square on its own, so every estimator stays unbiased; what changes is the variance.
//! Light samples read from a drawn-ahead pool take their index from
//! [`PathSampler::pool_index`]: uniform under the independent kind; under Sobol' an aligned
//! block of the pool's own Sobol' net per pixel and vertex, the light slot's stratification
//! without a draw at each point. The RIS reservoir's choice comes from the pixel's
//! independent stream under both kinds.
//!
//! Sobol' points have 32 bits; the 53-bit `f64` draws fill the low 21 bits from the
//! independent stream, so regions of probability below `2^-32` stay reachable (a one-texel
//! sun leaves the rest of an 8K map with tiny probabilities).

use super::render::pixel_rng;
use rand::Rng;
use rand_pcg::Pcg32;
use serde::{Deserialize, Serialize};
use sobol_burley::parts::{hash, owen_scramble_rev, u32_to_f32_norm};
use std::fmt;
use std::str::FromStr;

/// Which sequence a render's paths draw from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SamplerKind {
    /// One PCG32 stream per pixel.
    #[default]
    Independent,
    /// Owen-scrambled Sobol' per pixel and decision (see the module docs).
    Sobol,
}

impl SamplerKind {
    pub const ALL: [SamplerKind; 2] = [SamplerKind::Independent, SamplerKind::Sobol];

    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Independent => "independent",
            SamplerKind::Sobol => "sobol",
        }
    }
}

impl fmt::Display for SamplerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SamplerKind {
    type Err = crate::error::UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        SamplerKind::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| crate::error::UnknownName {
            what: "sampler",
            given: s.into(),
            expected: "independent or sobol".into(),
        })
    }
}

/// A decision a path vertex draws numbers for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slot {
    /// The jitter inside the pixel (vertex 0 only).
    Camera,
    /// The BSDF sample that extends the path.
    Bsdf,
    /// Light sample `k` (`k > 0` only for RIS candidates).
    Light(u32),
    /// The sample of sun `k`.
    Sun(u32),
}

impl Slot {
    fn code(self) -> u32 {
        match self {
            Slot::Camera => 0,
            Slot::Bsdf => 1,
            Slot::Light(k) => 2 + 2 * k,
            Slot::Sun(k) => 3 + 2 * k,
        }
    }
}

/// The numbers of one pixel's paths: its independent stream, and under Sobol' the pixel's
/// seed and the index of the sample being traced.
pub struct PathSampler {
    rng: Pcg32,
    sobol: Option<SobolState>,
    vertex: u32,
}

struct SobolState {
    pixel_seed: u64,
    sample_index: u32,
}

/// One 32-bit point of the 2D Owen-scrambled Sobol' sequence `seed` at `index`
/// (`index < 2^16`): the first two dimensions of `sobol_burley::sample(index, d, seed)`,
/// kept as integers. Those two Sobol' dimensions have closed forms, so no loop over the index
/// bits: in the reversed-bit domain the crate scrambles in, dimension 0 (van der Corput) is the
/// index itself and dimension 1 (Pascal's matrix mod 2: output bit `p` is the XOR of the index
/// bits `j` with `p ⊆ j`, by Lucas' theorem) its superset transform, five shift-and-mask steps.
#[inline]
pub fn sobol_owen_2d(index: u32, seed: u32) -> [u32; 2] {
    let shuffled = owen_scramble_rev(index.reverse_bits(), hash(seed ^ 0x79c6_8e4a));
    // The crate reads the top 16 bits of the reversed shuffled index.
    let n = (shuffled & 0xffff_0000).reverse_bits();
    let mut pascal = n;
    for (shift, mask) in [(1, 0x5555_5555u32), (2, 0x3333_3333), (4, 0x0f0f_0f0f), (8, 0x00ff_00ff), (16, 0x0000_ffff)]
    {
        pascal ^= (pascal >> shift) & mask;
    }
    let scramble = seed.wrapping_mul(0x9c8f_2d3b);
    [
        owen_scramble_rev(n, hash(scramble ^ 0x912f_69ba)).reverse_bits(),
        owen_scramble_rev(pascal, hash(scramble ^ 0x174f_18ab)).reverse_bits(),
    ]
}

/// SplitMix64's finaliser: a bijection of `u64` that spreads nearby inputs.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl PathSampler {
    /// The sampler of pixel `pixel` of a render with `seed`: its independent stream is
    /// [`pixel_rng`]`(seed, pixel)` under both kinds.
    pub fn new(kind: SamplerKind, seed: u64, pixel: u64) -> PathSampler {
        let sobol = (kind == SamplerKind::Sobol).then(|| SobolState {
            pixel_seed: mix64(mix64(seed ^ 0x5EED_50B0_1500_0000).wrapping_add(pixel)),
            sample_index: 0,
        });
        PathSampler { rng: pixel_rng(seed, pixel), sobol, vertex: 0 }
    }

    /// Begin the pixel's sample `index` (its camera vertex).
    pub fn start_sample(&mut self, index: u32) {
        if let Some(s) = &mut self.sobol {
            s.sample_index = index;
        }
        self.vertex = 0;
    }

    /// Move to path vertex `vertex` (1: the first surface hit).
    pub fn set_vertex(&mut self, vertex: u32) {
        self.vertex = vertex;
    }

    /// The independent stream, for numbers that are not stratified.
    pub fn rng(&mut self) -> &mut Pcg32 {
        &mut self.rng
    }

    /// The scrambling seed of `slot`'s sequence at the current vertex. Sobol' via
    /// sobol_burley holds 2^16 points; later samples start a fresh, independent sequence every
    /// 2^16 samples (still uniform, still stratified within each block).
    #[inline]
    fn slot_seed(&self, s: &SobolState, slot: Slot) -> u32 {
        let block = (s.sample_index >> 16) as u64;
        let key = (self.vertex as u64) << 40 ^ (slot.code() as u64) << 8 ^ block << 48;
        (mix64(s.pixel_seed ^ key) >> 32) as u32
    }

    fn sobol_bits(&self, slot: Slot) -> Option<[u32; 2]> {
        let s = self.sobol.as_ref()?;
        Some(sobol_owen_2d(s.sample_index & 0xFFFF, self.slot_seed(s, slot)))
    }

    /// The index of light draw `k` (of `draws` at this shading point) into a light pool of
    /// `len` entries (a power of two, a multiple of `draws`). Independent: uniform. Sobol': the
    /// pool is drawn again every `len / draws` samples; within that epoch, sample `j`'s draw
    /// `k` takes entry `(j draws + k) XOR r`, with `r` uniform per pixel, vertex and epoch, so
    /// the draws of a pixel's first `2^m` samples of the epoch are an aligned block of the
    /// pool's net, and each index on its own is uniform.
    #[inline]
    pub fn pool_index(&mut self, k: u32, draws: u32, len: usize) -> usize {
        match &self.sobol {
            Some(s) => {
                // Powers of two (the tracer's pools and draws are): shifts and a mask instead
                // of three integer divisions per light draw.
                let per_pool = if draws.is_power_of_two() {
                    len as u32 >> draws.trailing_zeros()
                } else {
                    len as u32 / draws.max(1)
                };
                let samples_per_pool = per_pool.max(1);
                let (epoch, j) = if samples_per_pool.is_power_of_two() {
                    (s.sample_index >> samples_per_pool.trailing_zeros(), s.sample_index & (samples_per_pool - 1))
                } else {
                    (s.sample_index / samples_per_pool, s.sample_index % samples_per_pool)
                };
                let key = (self.vertex as u64) << 40 ^ (epoch as u64) << 8 ^ 0x9001;
                let r = mix64(s.pixel_seed ^ key) as usize;
                ((j * draws + k) as usize ^ r) & (len - 1)
            }
            None => ((self.rng.random::<u32>() as u64 * len as u64) >> 32) as usize,
        }
    }

    /// Two uniform numbers in `[0, 1)` for `slot` at the current vertex.
    #[inline]
    pub fn get_2d(&mut self, slot: Slot) -> [f32; 2] {
        match self.sobol_bits(slot) {
            // The top 23 bits, exactly as `sobol_burley::sample` rounds them.
            Some(bits) => bits.map(u32_to_f32_norm),
            None => [self.rng.random::<f32>(), self.rng.random::<f32>()],
        }
    }

    /// Two uniform numbers in `[0, 1)` with 53 bits each (light sampling's inputs).
    #[inline]
    pub fn get_2d_f64(&mut self, slot: Slot) -> [f64; 2] {
        match self.sobol_bits(slot) {
            Some(bits) => bits.map(|b| {
                let low = self.rng.random::<u32>() >> 11;
                (((b as u64) << 21) | low as u64) as f64 * (1.0 / (1u64 << 53) as f64)
            }),
            None => [self.rng.random::<f64>(), self.rng.random::<f64>()],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sobol_points_match_the_crate() {
        for seed in [0u32, 1, 0xdead_beef] {
            for i in (0..300).chain([4095, 65535]) {
                let bits = sobol_owen_2d(i, seed);
                for (d, b) in bits.into_iter().enumerate() {
                    assert_eq!(
                        u32_to_f32_norm(b),
                        sobol_burley::sample(i, d as u32, seed),
                        "index {i} dim {d} seed {seed}"
                    );
                }
            }
        }
    }

    /// Every 2^k prefix of a slot's sequence puts exactly one point in each of the 2^k
    /// elementary intervals of each shape (a (0, k, 2)-net): the stratification the sampler
    /// exists for. Different slots must not share points.
    #[test]
    fn each_slot_is_a_net_and_slots_differ() {
        let mut s = PathSampler::new(SamplerKind::Sobol, 7, 1234);
        for k in [2u32, 4, 6] {
            let n = 1u32 << k;
            for slot in [Slot::Camera, Slot::Bsdf, Slot::Light(0), Slot::Light(3), Slot::Sun(0)] {
                for vertex in [0, 1, 2] {
                    let pts: Vec<[u32; 2]> = (0..n)
                        .map(|i| {
                            s.start_sample(i);
                            s.set_vertex(vertex);
                            s.sobol_bits(slot).unwrap()
                        })
                        .collect();
                    for bx in 0..=k {
                        let by = k - bx;
                        let mut seen = vec![false; n as usize];
                        for p in &pts {
                            let cx = if bx == 0 { 0 } else { p[0] >> (32 - bx) };
                            let cy = if by == 0 { 0 } else { p[1] >> (32 - by) };
                            let cell = (cx << by | cy) as usize;
                            assert!(!seen[cell], "slot {slot:?} vertex {vertex}: two points in cell {bx}x{by}");
                            seen[cell] = true;
                        }
                    }
                }
            }
        }
        let at = |s: &mut PathSampler, v, slot| {
            s.start_sample(5);
            s.set_vertex(v);
            s.get_2d(slot)
        };
        let a = at(&mut s, 1, Slot::Bsdf);
        let b = at(&mut s, 1, Slot::Light(0));
        let c = at(&mut s, 2, Slot::Bsdf);
        assert!(a != b && a != c && b != c);
    }

    #[test]
    fn uniform_in_f64_and_independent_kind_is_the_pixel_stream() {
        let mut s = PathSampler::new(SamplerKind::Sobol, 3, 9);
        let n = 1u32 << 12;
        let mut mean = [0.0f64; 2];
        for i in 0..n {
            s.start_sample(i);
            let u = s.get_2d_f64(Slot::Light(0));
            assert!(u.iter().all(|x| (0.0..1.0).contains(x)));
            mean[0] += u[0] / n as f64;
            mean[1] += u[1] / n as f64;
        }
        // A net's mean is within 1/n of 1/2 (independent draws: ~0.0045 at one sigma).
        assert!(mean.iter().all(|m| (m - 0.5).abs() < 2.0 / n as f64), "{mean:?}");
        let mut ind = PathSampler::new(SamplerKind::Independent, 3, 9);
        let mut rng = pixel_rng(3, 9);
        assert_eq!(ind.get_2d(Slot::Bsdf), [rng.random::<f32>(), rng.random::<f32>()]);
        assert!("sobol".parse::<SamplerKind>().is_ok() && "halton".parse::<SamplerKind>().is_err());
    }
}
