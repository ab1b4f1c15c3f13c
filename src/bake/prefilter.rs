//! GGX-prefiltered radiance (the split sum's first factor, Karis 2013 with `n = v = r`) and its
//! brute-force reference.
//!
//! For a normal `n` and width `alpha` the prefiltered value is
//! `P(n) = integral L(l) (n.l)+ D(h) dl / integral (n.l)+ D(h) dl` with `h = normalize(n + l)`.
//!
//! How the chain is baked ([`ChainSource`], [`LevelFilter`]): mip 0 is the source averaged
//! over each cube texel ([`resample::splat_pair_to_cube_strip`]); every glossy level filters mip 0,
//! split ([`super::split`]) into its few hot texels and the smooth rest, both summed exactly
//! (each texel's direction, solid angle and `D`, no sampling noise):
//! - each part at the finer of two pyramid levels: texels at most 1/8 of the lobe, or the
//!   finest level whose sum costs at most `FINE_LEVEL_PAIRS` texel pairs (broad lobes: the
//!   horizon's kink needs fine texels too);
//! - where the rest's plain sum would cost more than [`EXACT_MAX_PAIRS`] (the narrowest lobes
//!   of a 256 px chain), it is summed near and far ([`NEAR_LOBES`]): fine texels within three
//!   lobe widths of each tile of 16 x 16 outputs, coarse ones elsewhere;
//! - past [`NEAR_FAR_MAX_PAIRS`] (faces of 512 px and more at the narrowest lobes) the rest is
//!   filtered by importance sampling (Colbert and Krivanek 2007): `samples` GGX directions from
//!   one Hammersley set shared by every texel (no noise, no per-texel pattern), each read from
//!   the rest's pyramid with seamless trilinear filtering at the level whose texels match the
//!   sample's share of the lobe, `lod = log2(omega_sample / omega_texel) / 2`.
//!
//! The hot part is normalised by the lobe's integral `4 W(alpha)` ([`lobe_normalization`]),
//! the rest by its own weights, so a constant map stays constant at every level.
//!
//! Mip `m` of `M` has roughness `m / (M - 1)` and `alpha = roughness^2` (the lod mapping an
//! engine uses: `lod = roughness (M - 1)`). Cube mips are stored as 6:1 strips in KTX2 face
//! order.

use super::split::Split;
use super::texels::{d_of_cos, TexelSet};
use crate::brdf::ggx;
use crate::image::{HdrImage, Rgb};
use crate::mapping::{resample, Layout};
use crate::sampling::qmc::hammersley;
use crate::sampling::warp;
use glam::Vec3;
use rayon::prelude::*;
use std::sync::OnceLock;
use std::time::Instant;

/// Roughness of mip `m` in a chain of `mips` levels.
pub fn mip_roughness(m: usize, mips: usize) -> f32 {
    if mips <= 1 {
        0.0
    } else {
        m as f32 / (mips - 1) as f32
    }
}

/// Levels of a full chain from a `size` face down to 1x1: `floor(log2(size)) + 1`.
pub fn full_chain_length(size: usize) -> usize {
    (usize::BITS - size.max(1).leading_zeros()) as usize
}

/// Smallest face of the default chain: below it a face cannot hold the lobe of its roughness
/// to the lookup error the bake aims at (measured with seamless bilinear lookups at random
/// directions: 1-2 px faces of a 9-level chain read up to 5x off under a sun, 16 px faces of
/// roughness 1 within 1%), and Filament's prefilter stops there too.
pub const DEFAULT_SMALLEST_FACE: usize = 16;
/// Levels of the default chain at least (while the face allows).
pub const DEFAULT_MIN_LEVELS: usize = 5;

/// Levels of the default chain for a `size` face: down to [`DEFAULT_SMALLEST_FACE`], at least
/// [`DEFAULT_MIN_LEVELS`] (256 px: 5 levels, roughness 0, 0.25, 0.5, 0.75, 1).
pub fn default_chain_length(size: usize) -> usize {
    let full = full_chain_length(size);
    let to_smallest = full.saturating_sub(full_chain_length(DEFAULT_SMALLEST_FACE)) + 1;
    to_smallest.max(DEFAULT_MIN_LEVELS).min(full)
}

/// `W(alpha) = integral (n.l)+ D(h) / 4 dl`, the expected `(n.l)+` of a lobe sample.
pub fn lobe_normalization(alpha: f32) -> f64 {
    let n = 4096u32;
    let mut sum = 0.0f64;
    for k in 0..n {
        let h = warp::sample_ggx_ndf(alpha, hammersley(k, n));
        sum += (2.0 * h.z * h.z - 1.0).max(0.0) as f64;
    }
    sum / n as f64
}

/// The sanitized source, its pyramid and its split: what the brute-force references read.
pub struct PrefilterSource {
    image: HdrImage,
    layout: Layout,
    /// The colour of a constant map, whose every mip is that colour (no filtering needed).
    constant: Option<Rgb>,
    /// Power-preserving halvings of `image` (level 0 is `image` itself) down to
    /// [`REDUCED_SOURCE_MIN_TEXELS`], made when the full brute force first needs them (a bake's
    /// report reads the split instead).
    pyramid: OnceLock<Vec<HdrImage>>,
    /// The source split into hot texels and the rest, made when a report first needs it.
    split: OnceLock<std::sync::Arc<Split>>,
    /// The brightest texel's direction and the luminance floor of relative errors (1e-6 of the
    /// mean), made when a report first needs them.
    report_facts: OnceLock<(Option<Vec3>, f64)>,
}

impl PrefilterSource {
    pub fn new(img: &HdrImage, layout: Layout) -> PrefilterSource {
        let image = img.sanitized().0;
        let first = image.pixels()[0];
        let constant = image.pixels().iter().all(|p| *p == first).then_some(first);
        PrefilterSource {
            image,
            layout,
            constant,
            pyramid: OnceLock::new(),
            split: OnceLock::new(),
            report_facts: OnceLock::new(),
        }
    }

    fn pyramid(&self) -> &[HdrImage] {
        self.pyramid.get_or_init(|| {
            let mut pyramid = vec![self.image.clone()];
            loop {
                let last = pyramid.last().expect("level 0");
                let (w, h) = (last.width(), last.height());
                if w * h / 4 < REDUCED_SOURCE_MIN_TEXELS
                    || w % 2 != 0
                    || h % 2 != 0
                    || self.layout.validate(w / 2, h / 2).is_err()
                {
                    break;
                }
                let next = resample::halve(last, self.layout);
                pyramid.push(next);
            }
            pyramid
        })
    }

    /// Index of the coarsest pyramid level whose texels are at most `fraction` of the lobe's
    /// angular width (0, the source, if none is fine enough).
    fn level_index(&self, alpha: f32, fraction: f64) -> usize {
        let lobe_angle = super::split::lobe_angle(alpha);
        let pyramid = self.pyramid();
        (0..pyramid.len())
            .rev()
            .find(|&i| {
                let img = &pyramid[i];
                (4.0 * std::f64::consts::PI / (img.width() * img.height()) as f64).sqrt() <= lobe_angle * fraction
            })
            .unwrap_or(0)
    }

    /// Brute-force `P(n)` (see [`reference()`]) over the source, or over a power-preserving
    /// halving of it whose texels are at most 1/32 of the lobe's width and that has at least
    /// 512 x 256 texels (where the source has), so that it stays affordable on 4K maps.
    pub fn reference(&self, n: Vec3, alpha: f32) -> Rgb {
        reference(self.reference_image(alpha), self.layout, n, alpha)
    }

    fn reference_image(&self, alpha: f32) -> &HdrImage {
        // As fine as REFERENCE_MAX_TEXELS allows even for broad lobes: the horizon's kink needs
        // fine texels at any roughness.
        let pyramid = self.pyramid();
        let affordable = (0..pyramid.len())
            .find(|&j| pyramid[j].pixels().len() <= REFERENCE_MAX_TEXELS)
            .unwrap_or(pyramid.len() - 1);
        &pyramid[self.level_index(alpha, 1.0 / 32.0).min(affordable)]
    }

    /// The texels [`Self::reference`] sums over for `alpha` (the chosen pyramid level split
    /// into its `k x k` sub-texels), gathered once so that many directions can be evaluated
    /// with [`TexelSet::prefiltered`] without recomputing each texel's direction and solid
    /// angle: `set.prefiltered(n, alpha)` equals `self.reference(n, alpha)` up to rounding.
    pub fn reference_texels(&self, alpha: f32) -> TexelSet {
        let img = self.reference_image(alpha);
        subdivided_set(img, self.layout, subtexels(img, alpha), |_| true)
    }

    /// The report's reference for `alpha`: the source's hot texels exactly (full resolution,
    /// split into sub-texels when the lobe is narrow) and its smooth rest over the finer of the
    /// coarsest level of its pyramid with texels at most 1/12 of the lobe and the finest one of at
    /// most 512 x 256 texels. Equal to [`Self::reference`] within
    /// the tests' 0.5% and a fraction of its cost, because the rest is smooth.
    pub fn split_reference(&self, alpha: f32) -> SplitReference {
        let split = self.split();
        let hot = if split.hot_texels == 0 {
            TexelSet::default()
        } else {
            let img = split.hot(0);
            subdivided_set(img, self.layout, subtexels(img, alpha), |c| c.iter().any(|v| *v > 0.0))
        };
        // As fine as REFERENCE_MAX_TEXELS allows even for broad lobes (the horizon's kink needs
        // fine texels at any roughness), REFERENCE_BROAD_MAX_TEXELS for lobes whose 1/12 is
        // coarser than that anyway.
        let finest_within = |texels: usize| {
            (0..split.levels()).find(|&j| split.rest(j).pixels().len() <= texels).unwrap_or(split.levels() - 1)
        };
        let by_lobe = split.level_for(alpha, REFERENCE_TEXEL_SHARE);
        let affordable = finest_within(REFERENCE_MAX_TEXELS);
        let level = if by_lobe > affordable { by_lobe.min(finest_within(REFERENCE_BROAD_MAX_TEXELS)) } else { by_lobe };
        let rest = split.rest_set(level);
        SplitReference { alpha, hot, rest }
    }

    /// The source split into its hot texels and the rest (made on first use).
    pub fn split(&self) -> &std::sync::Arc<Split> {
        self.split.get_or_init(|| std::sync::Arc::new(Split::new(&self.image, self.layout)))
    }

    /// The sanitized source and its layout.
    pub fn source(&self) -> (&HdrImage, Layout) {
        (&self.image, self.layout)
    }

    /// The colour of a constant map.
    pub fn constant(&self) -> Option<Rgb> {
        self.constant
    }

    fn report_facts(&self) -> (Option<Vec3>, f64) {
        *self.report_facts.get_or_init(|| {
            let (w, h) = (self.image.width(), self.image.height());
            let omegas = self.layout.texel_solid_angles(w, h);
            let lum = |i: usize| crate::luminance(self.image.pixels()[i]).max(0.0);
            let (power, area) = (0..w * h)
                .into_par_iter()
                .map(|i| (lum(i) as f64 * omegas[i], omegas[i]))
                .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
            let brightest = (0..w * h)
                .into_par_iter()
                .filter(|&i| omegas[i] > 0.0)
                .max_by(|&a, &b| lum(a).total_cmp(&lum(b)).then(b.cmp(&a)))
                .filter(|&i| lum(i) > 0.0)
                .and_then(|i| self.layout.texel_dir(w, h, i % w, i / w));
            (brightest, (power / area.max(1e-30) * 1e-6).max(1e-30))
        })
    }
}

/// The texels of `img` for which `keep` holds, each split into `k x k` sub-texels with their
/// own directions and exact solid angles.
fn subdivided_set(img: &HdrImage, layout: Layout, k: usize, keep: impl Fn(Rgb) -> bool) -> TexelSet {
    if k == 1 {
        return TexelSet::filtered(img, layout, keep);
    }
    let (w, h) = (img.width(), img.height());
    let (fw, fh) = (w * k, h * k);
    let mut set = TexelSet::default();
    for y in 0..h {
        for x in 0..w {
            let c = img.get(x, y);
            if !keep(c) {
                continue;
            }
            for fy in y * k..(y + 1) * k {
                for fx in x * k..(x + 1) * k {
                    let omega = layout.texel_solid_angle(fw, fh, fx, fy);
                    if let (Some(d), true) = (layout.texel_dir(fw, fh, fx, fy), omega > 0.0) {
                        set.push(d, omega, c);
                    }
                }
            }
        }
    }
    set
}

/// [`PrefilterSource::split_reference`]'s texel sets for one lobe.
pub struct SplitReference {
    alpha: f32,
    hot: TexelSet,
    rest: TexelSet,
}

impl SplitReference {
    /// The reference `P(n)`.
    pub fn at(&self, n: Vec3) -> Rgb {
        let rest = self.rest.ggx_sums(n, self.alpha);
        let hot = self.hot.ggx_sums(n, self.alpha);
        if rest[3] > 0.0 {
            [0, 1, 2].map(|k| ((rest[k] + hot[k]) / rest[3]) as f32)
        } else {
            [0.0; 3]
        }
    }
}

/// Brute-force prefiltered radiance over every texel of `img` (already sanitized), each texel
/// split into `k x k` sub-texels with exact solid angles when the lobe is narrow compared with
/// a texel (`k ~ 8 x texel angle / lobe angle`, at most 16), so `D` is integrated across the
/// texel instead of read at its centre.
pub fn reference(img: &HdrImage, layout: Layout, n: Vec3, alpha: f32) -> Rgb {
    let (w, h) = (img.width(), img.height());
    let alpha = alpha.max(warp::MIN_ALPHA);
    let k = subtexels(img, alpha);
    let (fw, fh) = (w * k, h * k);
    let (num, den) = (0..fh)
        .into_par_iter()
        .map(|fy| {
            let mut num = [0.0f64; 3];
            let mut den = 0.0f64;
            for fx in 0..fw {
                let omega = layout.texel_solid_angle(fw, fh, fx, fy);
                let Some(l) = layout.texel_dir(fw, fh, fx, fy) else { continue };
                let cos = n.dot(l);
                if cos <= 0.0 || omega <= 0.0 {
                    continue;
                }
                let wgt = cos as f64 * d_of_cos(cos, alpha) * omega;
                let c = img.get(fx / k, fy / k);
                for ch in 0..3 {
                    num[ch] += c[ch] as f64 * wgt;
                }
                den += wgt;
            }
            (num, den)
        })
        .reduce(|| ([0.0; 3], 0.0), |a, b| ([a.0[0] + b.0[0], a.0[1] + b.0[1], a.0[2] + b.0[2]], a.1 + b.1));
    if den > 0.0 {
        num.map(|v| (v / den) as f32)
    } else {
        [0.0; 3]
    }
}

/// Sub-texels per axis [`reference()`] splits each texel of `img` into for `alpha`.
fn subtexels(img: &HdrImage, alpha: f32) -> usize {
    let alpha = alpha.max(warp::MIN_ALPHA);
    let texel_angle = (4.0 * std::f64::consts::PI / (img.width() * img.height()) as f64).sqrt();
    let lobe_angle = 2.0 * (alpha as f64).atan();
    ((8.0 * texel_angle / lobe_angle).ceil() as usize).clamp(1, 16)
}

/// The most texel pairs (outputs x rest texels) a level's rest is summed exactly over; above
/// it the rest is filtered by importance sampling.
pub const EXACT_MAX_PAIRS: usize = 160_000_000;
/// The report's reference sums the source's rest over texels at most this share of the lobe
/// (within 0.5% of the full brute force: tested).
const REFERENCE_TEXEL_SHARE: f64 = 1.0 / 12.0;
/// ... and over at most this many texels when the lobe allows coarser ones.
const REFERENCE_MAX_TEXELS: usize = 512 * 256;
/// The report's reference rest for broad lobes keeps at most this many texels (measured on the
/// shared HDRIs against the sum over every texel: within 0.05% at roughness 0.5 to 1).
const REFERENCE_BROAD_MAX_TEXELS: usize = 256 * 128;
/// A part of a level is summed at the finest pyramid level within this many texel pairs.
const FINE_LEVEL_PAIRS: usize = 60_000_000;
/// The most texel pairs a near-far level sums; above it the rest is filtered by importance
/// sampling (faces of 512 px and more at the narrowest lobes).
pub const NEAR_FAR_MAX_PAIRS: usize = 2_000_000_000;
/// Near-far levels read the fine level within this many lobe widths of each output (measured
/// on the shared HDRIs at roughness 0.25: 3 and 4 lobes give the same lookup errors, 0.03% to
/// 0.13% median; 2 lobes leaves the far cells' centre reads 1% off).
pub const NEAR_LOBES: f64 = 3.0;
/// The fine level of a near-far level has texels at most this share of the lobe (1/8 gave the
/// same lookup error at 1.3x the time).
const NEAR_TEXEL_SHARE: f64 = 1.0 / 4.0;
/// The coarse level's texels are at most this share of the near angle.
const FAR_TEXEL_SHARE: f64 = 1.0 / 6.0;
/// Past this many near angles a near-far level reads an outer level, whose texels are at most
/// [`FAR_TEXEL_SHARE`] of that angle (`D` falls as the fourth power of the angle out there:
/// 46% fewer texel pairs at roughness 0.25 of a 256 px chain, lookups unchanged).
const OUTER_FACTOR: f64 = 3.0;
/// The source pyramid for the references keeps at least this many texels (128 x 64).
pub const REDUCED_SOURCE_MIN_TEXELS: usize = 128 * 64;
/// Texels of a filter's pyramid level at most this share of the lobe's width.
const FILTER_TEXEL_SHARE: f64 = 1.0 / 8.0;

/// The specular chain's source: mip 0 on the cube and its split into hot texels and the rest.
pub struct ChainSource {
    /// Face edge of mip 0.
    pub size: usize,
    pub mip0: HdrImage,
    /// The rest on the cube: mip 0 less the source's hot texels (nothing hot in it).
    pub split: Split,
    /// The source's split, whose hot texels every level sums at their own directions and
    /// solid angles (the cube would move a sun by up to half a texel and weigh it by the cube
    /// texel's solid angle).
    pub hot: std::sync::Arc<Split>,
    constant: Option<Rgb>,
    /// Time of the resampling to mip 0, and of the split and its pyramids.
    pub mip0_seconds: f64,
    pub split_seconds: f64,
}

impl ChainSource {
    /// Resample `src` to a cube of `size` faces on the CPU and split it.
    pub fn new(src: &PrefilterSource, size: usize) -> ChainSource {
        Self::on(src, size, &super::device::Cpu).expect("the CPU does every pass")
    }

    /// [`Self::new`] with mip 0 made by `device`.
    pub fn on(
        src: &PrefilterSource,
        size: usize,
        device: &dyn super::device::BakeDevice,
    ) -> Result<ChainSource, super::device::DeviceError> {
        let t0 = Instant::now();
        let size = size.max(1);
        let hot = src.split().clone();
        let (mip0, hot_cube) = device.mip0(src, size)?;
        let mip0_seconds = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let mut rest = mip0.clone();
        if let Some(hc) = &hot_cube {
            for (r, h) in rest.pixels_mut().iter_mut().zip(hc.pixels()) {
                *r = [0, 1, 2].map(|k| (r[k] - h[k]).max(0.0));
            }
        }
        let split = Split::rest_only(rest, Layout::CubeStrip);
        Ok(ChainSource {
            size,
            mip0,
            split,
            hot,
            constant: src.constant,
            mip0_seconds,
            split_seconds: t1.elapsed().as_secs_f64(),
        })
    }
}

/// The rest's texels near a direction at a fine level and far from it at a coarse one: the
/// exact sum of a narrow lobe, at the cost of the texels within [`NEAR_LOBES`] lobe widths.
///
/// Cells are the texels of the coarse level; the fine texels are stored cell by cell. A cell
/// whose every point is within `near_angle` of some direction of a tile of outputs contributes
/// its fine texels to that tile, every other cell its coarse texel. The rest is smooth (it holds
/// no value above the split's threshold), so a far cell's radiance is its mean; `D` changes
/// slowly that far from the peak, so reading it at the cell's centre costs little. Outer cells
/// are the texels of a coarser level still, each holding its cells (stored outer cell by outer
/// cell): one beyond `outer_angle` of the tile contributes its own texel instead of its cells.
pub(crate) struct NearFar {
    near_angle: f64,
    outer_angle: f64,
    pub(crate) fine: TexelSet,
    /// Fine texels of each cell, as a range of `fine`.
    pub(crate) cell_ranges: Vec<std::ops::Range<usize>>,
    /// Each cell's coarse texel (index = cell) and its centre direction and angular radius.
    pub(crate) coarse: TexelSet,
    pub(crate) cell_dirs: Vec<Vec3>,
    max_cell_radius: f64,
    /// Each outer cell's texel, centre direction and cells (a range of cell indices).
    pub(crate) outer: TexelSet,
    pub(crate) outer_dirs: Vec<Vec3>,
    pub(crate) outer_cells: Vec<std::ops::Range<usize>>,
    max_outer_radius: f64,
}

impl NearFar {
    fn new(split: &Split, fine_level: usize, coarse_level: usize, near_angle: f64) -> NearFar {
        let outer_angle = OUTER_FACTOR * near_angle;
        let outer_level = split.level_for_angle(outer_angle * FAR_TEXEL_SHARE).max(coarse_level);
        let (fine_img, coarse_img, outer_img) =
            (split.rest(fine_level), split.rest(coarse_level), split.rest(outer_level));
        let (nf, nc, no) = (fine_img.height(), coarse_img.height(), outer_img.height());
        let (k, ko) = (nf / nc, nc / no);
        let (fw, fh) = (fine_img.width(), fine_img.height());
        let (cw, ow) = (coarse_img.width(), outer_img.width());
        let mut fine = TexelSet::with_capacity(fw * fh);
        let mut cell_ranges = Vec::with_capacity(6 * nc * nc);
        let mut cell_dirs = Vec::with_capacity(6 * nc * nc);
        let mut coarse = TexelSet::with_capacity(6 * nc * nc);
        let mut outer = TexelSet::with_capacity(6 * no * no);
        let (mut outer_dirs, mut outer_cells) = (Vec::new(), Vec::new());
        let (mut max_cell_radius, mut max_outer_radius) = (0.0f64, 0.0f64);
        let fine_omegas = Layout::CubeStrip.texel_solid_angles(fw, fh);
        let coarse_omegas = Layout::CubeStrip.texel_solid_angles(cw, nc);
        let outer_omegas = Layout::CubeStrip.texel_solid_angles(ow, no);
        let dir = |w: usize, h: usize, x: usize, y: usize| {
            Layout::CubeStrip.texel_dir(w, h, x, y).expect("strips have no empty cells")
        };
        // Outer cells never straddle faces: their edge divides the coarse face's.
        for oy in 0..no {
            for ox in 0..6 * no {
                let first_cell = cell_dirs.len();
                for cy in oy * ko..(oy + 1) * ko {
                    for cx in ox * ko..(ox + 1) * ko {
                        let start = fine.len();
                        for fy in cy * k..(cy + 1) * k {
                            for fx in cx * k..(cx + 1) * k {
                                fine.push(dir(fw, fh, fx, fy), fine_omegas[fy * fw + fx], fine_img.get(fx, fy));
                            }
                        }
                        cell_ranges.push(start..fine.len());
                        coarse.push(dir(cw, nc, cx, cy), coarse_omegas[cy * cw + cx], coarse_img.get(cx, cy));
                        let (d, radius) = cell_extent(cw, nc, cx, cy);
                        cell_dirs.push(d);
                        max_cell_radius = max_cell_radius.max(radius);
                    }
                }
                outer_cells.push(first_cell..cell_dirs.len());
                outer.push(dir(ow, no, ox, oy), outer_omegas[oy * ow + ox], outer_img.get(ox, oy));
                let (d, radius) = cell_extent(ow, no, ox, oy);
                outer_dirs.push(d);
                max_outer_radius = max_outer_radius.max(radius);
            }
        }
        NearFar {
            near_angle,
            outer_angle,
            fine,
            cell_ranges,
            coarse,
            cell_dirs,
            max_cell_radius,
            outer,
            outer_dirs,
            outer_cells,
            max_outer_radius,
        }
    }

    /// The texels for outputs within `radius` of `centre`.
    /// Mirror: `fn near_far_sums` in shaders/bake.wgsl (which sums the cells as it tests them).
    fn set_around(&self, centre: Vec3, radius: f64) -> TexelSet {
        let mut set = TexelSet::with_capacity(self.coarse.len() / 2 + self.fine.len() / 8);
        let [cos_near, cos_outer] = self.cos_limits(radius);
        for (o, od) in self.outer_dirs.iter().enumerate() {
            if centre.dot(*od) <= cos_outer {
                set.push_from(&self.outer, o);
                continue;
            }
            for i in self.outer_cells[o].clone() {
                if centre.dot(self.cell_dirs[i]) > cos_near {
                    set.extend_from(&self.fine, self.cell_ranges[i].clone());
                } else {
                    set.push_from(&self.coarse, i);
                }
            }
        }
        set
    }
}

impl NearFar {
    /// A cell is near outputs within `radius` of a centre when the cosine of the angle from the
    /// centre to the cell's centre is above the first: the angle is below near + radius + the
    /// cell's radius; the largest cell radius makes that one cosine per tile (a few more cells
    /// count as near, which only makes the sum finer). An outer cell is opened into its cells
    /// when the cosine to its centre is above the second (outer angle + radius + its radius).
    pub(crate) fn cos_limits(&self, radius: f64) -> [f32; 2] {
        let cos = |limit: f64| if limit >= std::f64::consts::PI { -2.0 } else { limit.cos() as f32 };
        [cos(self.near_angle + radius + self.max_cell_radius), cos(self.outer_angle + radius + self.max_outer_radius)]
    }

    /// Per tile of a `w x h` strip (rows of [`TILE`] x [`TILE`] tiles, as [`bake_tiled`] runs
    /// them): the tile's centre and the cosine limits of its near cells and opened outer cells.
    #[cfg_attr(not(feature = "gpu"), allow(dead_code))]
    pub(crate) fn tile_limits(&self, w: usize, h: usize) -> Vec<([f32; 3], [f32; 2])> {
        let (tiles_x, tiles_y) = (w.div_ceil(TILE), h.div_ceil(TILE));
        (0..tiles_x * tiles_y)
            .map(|t| {
                let (x0, y0) = ((t % tiles_x) * TILE, (t / tiles_x) * TILE);
                let (x1, y1) = ((x0 + TILE).min(w), (y0 + TILE).min(h));
                let (centre, radius) = tile_extent(w, h, x0, y0, x1, y1);
                (centre.to_array(), self.cos_limits(radius))
            })
            .collect()
    }
}

/// The texel sets a level's rest sums, for devices other than the CPU.
#[cfg_attr(not(feature = "gpu"), allow(dead_code))]
pub(crate) enum RestSets<'a> {
    /// One set for every output.
    One(&'a TexelSet),
    NearFar(&'a NearFar),
    /// Filtered importance sampling (no set).
    Sampled,
}

/// The centre direction of texel `(x, y)` of a `w x h` strip and the largest angle from it to
/// the texel's corners.
fn cell_extent(w: usize, h: usize, x: usize, y: usize) -> (Vec3, f64) {
    let centre = Layout::CubeStrip.texel_dir(w, h, x, y).expect("strips have no empty cells");
    // Corners just inside the texel, so that a corner on a face edge stays on this face.
    let inset = 1e-4;
    let radius = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
        .iter()
        .map(|&(a, b): &(f32, f32)| {
            let uv = glam::Vec2::new(
                (x as f32 + inset + a * (1.0 - 2.0 * inset)) / w as f32,
                (y as f32 + inset + b * (1.0 - 2.0 * inset)) / h as f32,
            );
            let corner = Layout::CubeStrip.uv_to_dir(uv).expect("strips have no empty cells");
            (centre.dot(corner) as f64).clamp(-1.0, 1.0).acos()
        })
        .fold(0.0, f64::max);
    (centre, radius)
}

/// Which method filters a level's rest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RestMethod {
    /// By cost, as the bake chooses.
    Auto,
    Exact,
    NearFar,
    Sampled,
}

/// How the rest of a level is filtered.
enum RestFilter {
    /// Exact sum over a level of the rest's pyramid.
    Exact(TexelSet),
    /// Exact sum, fine near each output and coarse far from it.
    NearFar(Box<NearFar>),
    /// Filtered importance sampling: per sample, the direction in the lobe's frame (z along
    /// the normal), its weight `(n.l)` and its level of detail.
    Sampled(Vec<(Vec3, f32, f32)>),
}

/// The filter of one glossy level, prepared once and evaluated at any direction.
pub struct LevelFilter {
    alpha: f32,
    hot: TexelSet,
    /// `1 / integral (n.l)+ D dl`, the hot part's normalisation.
    hot_scale: f64,
    rest: RestFilter,
}

impl LevelFilter {
    /// The filter of a level with roughness `roughness` and `face`-texel faces, with `samples`
    /// GGX samples where the rest is sampled.
    pub fn new(chain: &ChainSource, roughness: f32, face: usize, samples: u32) -> LevelFilter {
        Self::with_method(chain, roughness, face, samples, RestMethod::Auto)
    }

    /// [`Self::new`] with the rest's method forced (`Auto`: chosen by cost, as the bake does);
    /// a near-far filter needs a chain with a coarse level to spare and falls back otherwise.
    pub fn with_method(
        chain: &ChainSource,
        roughness: f32,
        face: usize,
        samples: u32,
        method: RestMethod,
    ) -> LevelFilter {
        let alpha = (roughness * roughness).max(warp::MIN_ALPHA);
        let split = &chain.split;
        let hot_scale = 1.0 / (4.0 * lobe_normalization(alpha)).max(1e-30);
        let outputs = 6 * face * face;
        // Each part at the finer of: texels at most 1/8 of the lobe, or the finest level whose
        // exact sum stays within FINE_LEVEL_PAIRS (a broad lobe still has the horizon's kink,
        // which coarse texels move: 8 px texels put a studio light's terminator 10% off).
        let hot_split = &chain.hot;
        let hot = if hot_split.hot_texels == 0 {
            TexelSet::default()
        } else {
            let levels = hot_split.hot_levels();
            let hot_level = (0..levels)
                .find(|&j| outputs.saturating_mul(hot_split.hot_count(j)) <= FINE_LEVEL_PAIRS)
                .unwrap_or(levels - 1)
                .min(hot_split.level_for(alpha, FILTER_TEXEL_SHARE));
            let img = hot_split.hot(hot_level);
            subdivided_set(img, hot_split.layout, subtexels(img, alpha), |c| c.iter().any(|v| *v > 0.0))
        };
        let level_texels = |j: usize| 6 * (chain.size >> j).max(1).pow(2);
        let rest_level = (0..split.levels())
            .find(|&j| outputs.saturating_mul(level_texels(j)) <= FINE_LEVEL_PAIRS)
            .unwrap_or(split.levels() - 1)
            .min(split.level_for(alpha, FILTER_TEXEL_SHARE));
        let rest_texels = level_texels(rest_level);
        let near_angle = NEAR_LOBES * super::split::lobe_angle(alpha);
        let coarse_level = split.level_for_angle(near_angle * FAR_TEXEL_SHARE);
        // The near cap of a tile's cells (angle near + two texel radii) and the far texels.
        let near_share =
            (1.0 - (near_angle + 2.0 * split.texel_angle(coarse_level)).min(std::f64::consts::PI).cos()) / 2.0;
        let near_far_texels =
            (near_share * rest_texels as f64) as usize + 6 * (chain.size >> coarse_level).max(1).pow(2);
        let auto = method == RestMethod::Auto;
        let fine_level = split.level_for(alpha, NEAR_TEXEL_SHARE);
        let rest = if method == RestMethod::Exact || (auto && outputs.saturating_mul(rest_texels) <= EXACT_MAX_PAIRS) {
            RestFilter::Exact(split.rest_set(rest_level))
        } else if coarse_level > fine_level
            && (method == RestMethod::NearFar
                || (auto && outputs.saturating_mul(near_far_texels) <= NEAR_FAR_MAX_PAIRS))
        {
            RestFilter::NearFar(Box::new(NearFar::new(split, fine_level, coarse_level, near_angle)))
        } else {
            let n = samples.max(1);
            let texel_omega = 4.0 * std::f64::consts::PI / (6 * chain.size * chain.size) as f64;
            let set = (0..n)
                .filter_map(|k| {
                    let h = warp::sample_ggx_ndf(alpha, hammersley(k, n));
                    let l = Vec3::new(2.0 * h.z * h.x, 2.0 * h.z * h.y, 2.0 * h.z * h.z - 1.0);
                    let pdf = ggx::d(h, alpha) as f64 / 4.0;
                    (l.z > 0.0 && pdf > 0.0).then(|| {
                        let sample_omega = 1.0 / (n as f64 * pdf);
                        let lod = (0.5 * (sample_omega / texel_omega).log2()).max(0.0) as f32;
                        (l, l.z, lod)
                    })
                })
                .collect();
            RestFilter::Sampled(set)
        };
        LevelFilter { alpha, hot, hot_scale, rest }
    }

    /// Whether the rest is summed exactly (no sample count applies).
    pub fn is_exact(&self) -> bool {
        !matches!(self.rest, RestFilter::Sampled(_))
    }

    /// The method the rest is filtered with.
    pub fn method(&self) -> RestMethod {
        match self.rest {
            RestFilter::Exact(_) => RestMethod::Exact,
            RestFilter::NearFar(_) => RestMethod::NearFar,
            RestFilter::Sampled(_) => RestMethod::Sampled,
        }
    }

    /// The rest's texels for outputs within `radius` of `centre` (near-far filters), or None
    /// where every output reads the same set.
    fn set_around(&self, centre: Vec3, radius: f64) -> Option<TexelSet> {
        match &self.rest {
            RestFilter::NearFar(nf) => Some(nf.set_around(centre, radius)),
            _ => None,
        }
    }

    /// Texels of the hot part this level sums.
    pub fn hot_texels(&self) -> usize {
        self.hot.len()
    }

    /// The GGX width, the hot part's texels and normalisation `1 / (4 W(alpha))`, and the
    /// rest's sets: what a device other than the CPU sums.
    #[cfg_attr(not(feature = "gpu"), allow(dead_code))]
    pub(crate) fn parts(&self) -> (f32, &TexelSet, f64, RestSets<'_>) {
        let rest = match &self.rest {
            RestFilter::Exact(set) => RestSets::One(set),
            RestFilter::NearFar(nf) => RestSets::NearFar(nf),
            RestFilter::Sampled(_) => RestSets::Sampled,
        };
        (self.alpha, &self.hot, self.hot_scale, rest)
    }

    /// The filtered value at direction `n`.
    pub fn at(&self, chain: &ChainSource, n: Vec3) -> Rgb {
        let around = self.set_around(n, 0.0);
        self.at_with(chain, n, around.as_ref())
    }

    /// [`Self::at`] with the rest's texels `around` `n` already gathered (near-far filters).
    /// Mirror: `fn level_values` in shaders/bake.wgsl (four at a time).
    fn at_with(&self, chain: &ChainSource, n: Vec3, around: Option<&TexelSet>) -> Rgb {
        let hot = self.hot.ggx_sums(n, self.alpha);
        let exact = |set: &TexelSet| {
            let s = set.ggx_sums(n, self.alpha);
            if s[3] > 0.0 {
                [0, 1, 2].map(|k| s[k] / s[3])
            } else {
                [0.0; 3]
            }
        };
        let rest = match &self.rest {
            RestFilter::Exact(set) => exact(set),
            RestFilter::NearFar(_) => exact(around.expect("gathered for near-far filters")),
            RestFilter::Sampled(samples) => {
                let (t, b) = warp::frame(n);
                let mut acc = [0.0f64; 3];
                let mut den = 0.0f64;
                for &(l, w, lod) in samples {
                    let d = (t * l.x + b * l.y + n * l.z).normalize();
                    let c = chain.split.rest_trilinear(d, lod);
                    for k in 0..3 {
                        acc[k] += (c[k] * w) as f64;
                    }
                    den += w as f64;
                }
                if den > 0.0 {
                    acc.map(|v| v / den)
                } else {
                    [0.0; 3]
                }
            }
        };
        [0, 1, 2].map(|k| (rest[k] + hot[k] * self.hot_scale) as f32)
    }
}

/// One baked mip.
#[derive(Clone, Debug)]
pub struct Mip {
    pub level: usize,
    pub roughness: f32,
    pub size: usize,
    /// Six faces side by side (KTX2 order), `6 size x size`.
    pub strip: HdrImage,
    pub seconds: f64,
}

/// Bake mip `level` of a `mips`-level chain (face edge `chain.size >> level`) with `samples`
/// GGX samples per texel where the rest is sampled.
pub fn bake_mip(chain: &ChainSource, level: usize, mips: usize, samples: u32) -> Mip {
    bake_level(chain, level, mips, samples, &super::device::Cpu).expect("the CPU does every pass").0
}

/// [`bake_mip`] on `device`, with the level's filter (None for mip 0 and constant maps) for
/// [`mip_error`].
pub fn bake_level(
    chain: &ChainSource,
    level: usize,
    mips: usize,
    samples: u32,
    device: &dyn super::device::BakeDevice,
) -> Result<(Mip, Option<LevelFilter>), super::device::DeviceError> {
    let t0 = Instant::now();
    let face = (chain.size >> level).max(1);
    let roughness = mip_roughness(level, mips);
    let (w, h) = Layout::CubeStrip.dims_for_size(face);
    let (strip, filter) = if let Some(c) = chain.constant {
        // Every filter of a constant map is that constant: nothing to compute.
        (HdrImage::filled(w, h, c), None)
    } else if level == 0 {
        (chain.mip0.clone(), None)
    } else {
        let filter = device.level_filter(chain, roughness, face, samples);
        let strip = device.level(chain, &filter, face)?;
        (strip, Some(filter))
    };
    let seconds = t0.elapsed().as_secs_f64() + if level == 0 { chain.mip0_seconds } else { 0.0 };
    Ok((Mip { level, roughness, size: face, strip, seconds }, filter))
}

impl LevelFilter {
    /// The level of `face`-texel faces through this filter on the CPU, as a strip.
    pub fn bake_strip(&self, chain: &ChainSource, face: usize) -> HdrImage {
        let (w, h) = Layout::CubeStrip.dims_for_size(face.max(1));
        if matches!(self.rest, RestFilter::NearFar(_)) {
            bake_tiled(chain, self, w, h)
        } else {
            HdrImage::from_fn(w, h, |x, y| {
                let n = Layout::CubeStrip.texel_dir(w, h, x, y).expect("strips have no empty cells");
                self.at(chain, n)
            })
        }
    }
}

/// Outputs per tile side of a near-far level: a tile's cells are gathered once.
const TILE: usize = 16;

/// A near-far level, tile by tile: each tile of `TILE x TILE` outputs gathers the rest's texels
/// around it once.
fn bake_tiled(chain: &ChainSource, filter: &LevelFilter, w: usize, h: usize) -> HdrImage {
    let tiles_x = w.div_ceil(TILE);
    let tiles_y = h.div_ceil(TILE);
    let tiles: Vec<Vec<(usize, usize, Rgb)>> = (0..tiles_x * tiles_y)
        .into_par_iter()
        .map(|t| {
            let (x0, y0) = ((t % tiles_x) * TILE, (t / tiles_x) * TILE);
            let (x1, y1) = ((x0 + TILE).min(w), (y0 + TILE).min(h));
            // Tiles never straddle faces: faces are `h` wide and `TILE` divides them or the
            // tile is the whole face.
            let (centre, radius) = tile_extent(w, h, x0, y0, x1, y1);
            let around = filter.set_around(centre, radius);
            let mut out = Vec::with_capacity((x1 - x0) * (y1 - y0));
            for y in y0..y1 {
                for x in x0..x1 {
                    let n = Layout::CubeStrip.texel_dir(w, h, x, y).expect("strips have no empty cells");
                    out.push((x, y, filter.at_with(chain, n, around.as_ref())));
                }
            }
            out
        })
        .collect();
    let mut img = HdrImage::new(w, h);
    for (x, y, c) in tiles.into_iter().flatten() {
        img.set(x, y, c);
    }
    img
}

/// The direction at the centre of the tile `[x0, x1) x [y0, y1)` of a strip and the largest
/// angle from it to the tile's texel centres.
fn tile_extent(w: usize, h: usize, x0: usize, y0: usize, x1: usize, y1: usize) -> (Vec3, f64) {
    let dir = |x: usize, y: usize| Layout::CubeStrip.texel_dir(w, h, x, y).expect("strips have no empty cells");
    let corners = [dir(x0, y0), dir(x1 - 1, y0), dir(x0, y1 - 1), dir(x1 - 1, y1 - 1)];
    let centre = corners.iter().copied().sum::<Vec3>().normalize();
    let radius = corners.iter().map(|c| (centre.dot(*c) as f64).clamp(-1.0, 1.0).acos()).fold(0.0, f64::max);
    (centre, radius)
}

/// Error of one mip against the reference, at fixed directions and as an engine reads it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MipError {
    pub level: usize,
    pub roughness: f32,
    pub samples: u32,
    /// The level's filter evaluated at [`error_directions`] (what the method gives, before
    /// the mip's resolution enters).
    pub mean_relative_luminance_error: f64,
    pub max_relative_luminance_error: f64,
    pub directions: usize,
    /// The mip read as an engine reads it: seamless bilinear lookups at
    /// [`LOOKUP_DIRECTIONS`] uniform random directions ([`super::grade::grade_directions`]).
    pub lookup_directions: usize,
    pub lookup_median_relative_error: f64,
    pub lookup_max_relative_error: f64,
    /// Baked / true luminance at the worst lookup, and its direction.
    pub lookup_worst_ratio: f64,
    pub lookup_worst_direction: [f32; 3],
    /// Time of the reference evaluation and the lookups (not part of the bake).
    pub reference_seconds: f64,
}

/// Random directions an error report reads each mip at.
pub const LOOKUP_DIRECTIONS: usize = 256;

/// The fixed directions the error reports use: a 64-point Fibonacci sphere plus the brightest
/// source texel's direction (where a sun makes or breaks a bake).
pub fn error_directions(src: &PrefilterSource) -> Vec<Vec3> {
    let mut dirs = super::sh::fibonacci_sphere(64);
    dirs.extend(src.report_facts().0);
    dirs
}

/// Compare mip `mip` with the reference: the level's filter at [`error_directions`] (mip 0:
/// the cube texel holding the direction against the source averaged over that texel), and
/// the mip read with seamless bilinear lookups at random directions (mip 0: against the source
/// read bilinearly). The glossy references are [`PrefilterSource::split_reference`].
/// `filter` is the level's filter from [`bake_level`] (None: built again).
pub fn mip_error(
    src: &PrefilterSource,
    chain: &ChainSource,
    mip: &Mip,
    samples: u32,
    filter: Option<&LevelFilter>,
) -> MipError {
    mip_error_with(src, chain, mip, samples, filter, &|_| [0.0; 3])
}

/// [`mip_error`] of a mip baked from `chain` plus `extra` (what was added to every texel
/// after the chain's filter: `bake --split-lights`'s disks), against the truth of `src`.
/// The level's filter at the fixed directions is read as `filter + extra`.
pub fn mip_error_with(
    src: &PrefilterSource,
    chain: &ChainSource,
    mip: &Mip,
    samples: u32,
    filter: Option<&LevelFilter>,
    extra: &(dyn Fn(Vec3) -> Rgb + Sync),
) -> MipError {
    let t0 = Instant::now();
    let dirs = error_directions(src);
    let lookups = super::grade::grade_directions(LOOKUP_DIRECTIONS);
    let (w, h) = (mip.strip.width(), mip.strip.height());
    // Luminances floored at 1e-6 of the map's mean, so that black regions compare as equal.
    let floor = src.report_facts().1;
    let rel = |got: Rgb, want: Rgb| {
        let (yg, yw) = ((crate::luminance(got) as f64).max(floor), (crate::luminance(want) as f64).max(floor));
        ((yg - yw).abs() / yw, yg / yw)
    };
    let (fixed, looked): (Vec<f64>, Vec<(f64, f64)>) = if mip.level == 0 || src.constant.is_some() {
        let fixed = dirs
            .par_iter()
            .map(|&d| {
                let (x, y) = Layout::CubeStrip.texel_of_dir(w, h, d);
                let want =
                    resample::average_over_texel(&src.image, src.layout, Layout::CubeStrip, w, h, x, y, Some(32));
                rel(mip.strip.get(x, y), want).0
            })
            .collect();
        let looked = lookups
            .par_iter()
            .map(|&d| {
                let want = if mip.level == 0 {
                    resample::sample_bilinear(&src.image, src.layout, d)
                } else {
                    src.constant.expect("constant")
                };
                rel(resample::sample_seamless_bilinear(&mip.strip, Layout::CubeStrip, d), want)
            })
            .collect();
        (fixed, looked)
    } else {
        let alpha = mip.roughness * mip.roughness;
        let truth = src.split_reference(alpha);
        let built;
        let filter = match filter {
            Some(f) => f,
            None => {
                built = LevelFilter::new(chain, mip.roughness, mip.size, samples);
                &built
            }
        };
        let fixed = dirs
            .par_iter()
            .map(|&d| {
                let (f, e) = (filter.at(chain, d), extra(d));
                rel([f[0] + e[0], f[1] + e[1], f[2] + e[2]], truth.at(d)).0
            })
            .collect();
        let looked = lookups
            .par_iter()
            .map(|&d| rel(resample::sample_seamless_bilinear(&mip.strip, Layout::CubeStrip, d), truth.at(d)))
            .collect();
        (fixed, looked)
    };
    let mut sorted: Vec<f64> = looked.iter().map(|e| e.0).collect();
    sorted.sort_by(f64::total_cmp);
    let worst = looked
        .iter()
        .enumerate()
        .max_by(|a, b| a.1 .1.max(1e-30).ln().abs().total_cmp(&b.1 .1.max(1e-30).ln().abs()))
        .map(|(i, e)| (e.1, lookups[i]))
        .unwrap_or((1.0, Vec3::Y));
    MipError {
        level: mip.level,
        roughness: mip.roughness,
        samples,
        mean_relative_luminance_error: fixed.iter().sum::<f64>() / fixed.len().max(1) as f64,
        max_relative_luminance_error: fixed.iter().cloned().fold(0.0, f64::max),
        directions: dirs.len(),
        lookup_directions: lookups.len(),
        lookup_median_relative_error: sorted.get(sorted.len() / 2).copied().unwrap_or(0.0),
        lookup_max_relative_error: sorted.last().copied().unwrap_or(0.0),
        lookup_worst_ratio: worst.0,
        lookup_worst_direction: worst.1.to_array(),
        reference_seconds: t0.elapsed().as_secs_f64(),
    }
}
