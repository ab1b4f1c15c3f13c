//! Conversion between layouts with supersampled filtering.
//!
//! Each output texel averages `k x k` stratified sub-samples of its uv footprint, each weighted
//! by the output layout's solid-angle Jacobian, so the value is the radiance averaged over the
//! texel's solid angle. A source much finer than the output is first halved (2x2 texels averaged
//! with their exact solid angles, which preserves power exactly) until it has less than 16
//! times the output's texels, so that 16 sub-samples per axis still see every source texel.
//! Then the filter is chosen per output texel from the local ratio `r` of output to source
//! texel solid angle: where the output is coarser (`r >= 1`) the source is read as the
//! piecewise-constant function it is (nearest texel) with `k ~ 4 sqrt(r)` (at most
//! [`MAX_AUTO_SUPERSAMPLE`]), so every source texel gets about 16 sub-samples and power
//! carries over, also at the poles of an equirect source whose texels are tiny; where the
//! output is finer (upsampling) the source is read bilinearly with `k = 2`. Reads are periodic
//! in u for equirect (clamped at the poles), mirrored across the border of octahedral maps
//! (which is how their edges wrap), clamped at face edges for cube atlases.

use super::{cube, Layout};
use crate::error::ErrorKind;
use crate::image::{HdrImage, Rgb};
use glam::{Vec2, Vec3};

/// Largest supersampling factor per axis chosen automatically.
pub const MAX_AUTO_SUPERSAMPLE: u32 = 16;

/// Texels of a `w x h` image in `layout` that carry data (cube atlases leave cells unused).
fn used_texels(layout: Layout, w: usize, h: usize) -> usize {
    match layout.atlas() {
        Some(a) => 6 * (w / a.cols) * (w / a.cols),
        None => w * h,
    }
}

/// Halve `src` while it has at least 16 times `target_texels` and even dimensions (whole
/// faces for atlases); `None` if no halving was needed.
fn halve_while_much_finer(src: &HdrImage, layout: Layout, target_texels: usize) -> Option<HdrImage> {
    let mut current: Option<HdrImage> = None;
    loop {
        let img = current.as_ref().unwrap_or(src);
        let (w, h) = (img.width(), img.height());
        let face_even = layout.atlas().is_none_or(|a| (w / a.cols) % 2 == 0);
        if used_texels(layout, w, h) < 16 * target_texels || w % 2 != 0 || h % 2 != 0 || !face_even {
            return current;
        }
        current = Some(halve(img, layout));
    }
}

/// One 2x2 box reduction weighted by the children's solid angles. Texels of every layout nest,
/// so each parent covers exactly its four children and power is preserved (exactly for the
/// closed-form equirect and cube solid angles; the standard octahedral map uses its Jacobian at
/// the child centres, which is accurate to second order).
pub fn halve(img: &HdrImage, layout: Layout) -> HdrImage {
    let (w, h) = (img.width(), img.height());
    // Equirect texels' solid angles depend on their row only: one weight a row, not a
    // per-texel table (268 MB at 8192 x 4096). Cube layouts read their table; the octahedral
    // map its Jacobian.
    let rows: Option<Vec<f64>> =
        (layout == Layout::Equirect).then(|| (0..h).map(|y| layout.texel_solid_angle(w, h, 0, y)).collect());
    let table = (rows.is_none() && layout != Layout::Octahedral).then(|| layout.texel_solid_angles(w, h));
    let weight = |x: usize, y: usize| -> f64 {
        match (&rows, &table) {
            (Some(r), _) => r[y],
            (None, Some(t)) => t[y * w + x],
            (None, None) => {
                let uv = Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
                layout.jacobian(uv) as f64
            }
        }
    };
    HdrImage::from_fn(w / 2, h / 2, |px, py| {
        let mut acc = WeightedMean::default();
        for (x, y) in [(2 * px, 2 * py), (2 * px + 1, 2 * py), (2 * px, 2 * py + 1), (2 * px + 1, 2 * py + 1)] {
            acc.add(img.get(x, y), weight(x, y));
        }
        acc.mean()
    })
}

/// Weighted average of colours in f64 (black when no weight was added).
#[derive(Default)]
struct WeightedMean {
    sum: [f64; 3],
    weight: f64,
}

impl WeightedMean {
    #[inline]
    fn add(&mut self, c: Rgb, w: f64) {
        for (s, v) in self.sum.iter_mut().zip(c) {
            *s += v as f64 * w;
        }
        self.weight += w;
    }

    fn mean(&self) -> Rgb {
        if self.weight > 0.0 {
            self.sum.map(|s| (s / self.weight) as f32)
        } else {
            [0.0; 3]
        }
    }
}

/// Bilinear read of `img` (in `layout`) in direction `d` (cube layouts: per face, clamped at
/// its edges; [`sample_seamless_bilinear`] reads across them).
pub fn sample_bilinear(img: &HdrImage, layout: Layout, d: Vec3) -> Rgb {
    let (w, h) = (img.width(), img.height());
    match layout {
        Layout::Equirect => {
            let uv = super::equirect::dir_to_uv(d);
            bilinear(uv.x * w as f32 - 0.5, uv.y * h as f32 - 0.5, |x, y| {
                let x = x.rem_euclid(w as i64) as usize;
                let y = y.clamp(0, h as i64 - 1) as usize;
                img.get(x, y)
            })
        }
        Layout::Octahedral | Layout::EqualArea => {
            let uv = layout.dir_to_uv(d);
            bilinear(uv.x * w as f32 - 0.5, uv.y * h as f32 - 0.5, |x, y| {
                let (x, y) = octahedral_wrap(x, y, w as i64, h as i64);
                img.get(x, y)
            })
        }
        _ => {
            let atlas = layout.atlas().expect("cube layout");
            let n = w / atlas.cols;
            let (face, fuv) = cube::dir_to_face_uv(d);
            bilinear(fuv.x * n as f32 - 0.5, fuv.y * n as f32 - 0.5, |i, j| {
                let i = i.clamp(0, n as i64 - 1) as usize;
                let j = j.clamp(0, n as i64 - 1) as usize;
                let (x, y) = atlas.face_texel_to_atlas_texel(n, face, i, j);
                img.get(x, y)
            })
        }
    }
}

/// Seamless bilinear read of a cube atlas `img` (any cube layout) in direction `d`, as a GPU
/// filters a cube map with seamless filtering on (D3D10 and later, Vulkan,
/// `GL_TEXTURE_CUBE_MAP_SEAMLESS`), which is how an engine reads a baked cube: a tap that falls
/// off its face reads the texel of the neighbouring face that the face plane, extended over
/// the edge, reaches; a tap off two edges at once (a cube corner, where only three texels
/// meet) is the mean of the other three taps. [`sample_bilinear`] instead clamps each face.
/// The split-sum shading and `bake::grade` read cubes with it.
/// Mirror: `fn seamless_cube_bilinear` in shaders/split_sum.wgsl.
pub fn sample_seamless_bilinear(img: &HdrImage, layout: Layout, d: Vec3) -> Rgb {
    let atlas = layout.atlas().expect("a cube layout");
    let n = img.width() / atlas.cols;
    let (face, fuv) = cube::dir_to_face_uv(d);
    let x = fuv.x as f64 * n as f64 - 0.5;
    let y = fuv.y as f64 * n as f64 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
    let texel = |i: i64, j: i64| -> Option<Rgb> {
        let inside = |k: i64| (0..n as i64).contains(&k);
        let (fi, fj) = match (inside(i), inside(j)) {
            (true, true) => (face, (i as usize, j as usize)),
            (false, false) => return None,
            _ => {
                // The texel centre on the extended face plane, and the texel holding it on
                // the neighbouring face.
                let s = 2.0 * (i as f64 + 0.5) / n as f64 - 1.0;
                let t = 2.0 * (j as f64 + 0.5) / n as f64 - 1.0;
                let (f2, uv2) = cube::dir_to_face_uv_f64(cube::face_st_to_cube_point(face, s, t));
                let k = |u: f64| ((u * n as f64).floor() as i64).clamp(0, n as i64 - 1) as usize;
                (f2, (k(uv2.x), k(uv2.y)))
            }
        };
        let (ax, ay) = atlas.face_texel_to_atlas_texel(n, fi, fj.0, fj.1);
        Some(img.get(ax, ay))
    };
    let (xi, yi) = (x0 as i64, y0 as i64);
    let mut taps = [texel(xi, yi), texel(xi + 1, yi), texel(xi, yi + 1), texel(xi + 1, yi + 1)];
    if let Some(missing) = taps.iter().position(Option::is_none) {
        let mut sum = [0.0f32; 3];
        for c in taps.iter().flatten() {
            for k in 0..3 {
                sum[k] += c[k] / 3.0;
            }
        }
        taps[missing] = Some(sum);
    }
    let [a, b, c, e] = taps.map(|t| t.expect("filled"));
    let mut out = [0.0f32; 3];
    for k in 0..3 {
        let top = a[k] + (b[k] - a[k]) * fx;
        let bottom = c[k] + (e[k] - c[k]) * fx;
        out[k] = top + (bottom - top) * fy;
    }
    out
}

/// Nearest-texel read of `img` (in `layout`) in direction `d`.
pub fn sample_nearest(img: &HdrImage, layout: Layout, d: Vec3) -> Rgb {
    let (x, y) = layout.texel_of_dir(img.width(), img.height(), d);
    img.get(x, y)
}

/// The border of an octahedral map wraps onto itself mirrored about each edge's midpoint.
fn octahedral_wrap(mut x: i64, mut y: i64, w: i64, h: i64) -> (usize, usize) {
    if y < 0 || y >= h {
        y = y.clamp(0, h - 1);
        x = w - 1 - x;
    }
    if x < 0 || x >= w {
        x = x.clamp(0, w - 1);
        y = h - 1 - y;
    }
    (x.clamp(0, w - 1) as usize, y.clamp(0, h - 1) as usize)
}

#[inline]
fn bilinear(px: f32, py: f32, fetch: impl Fn(i64, i64) -> Rgb) -> Rgb {
    let x0 = px.floor();
    let y0 = py.floor();
    let fx = px - x0;
    let fy = py - y0;
    let (x0, y0) = (x0 as i64, y0 as i64);
    let a = fetch(x0, y0);
    let b = fetch(x0 + 1, y0);
    let c = fetch(x0, y0 + 1);
    let d = fetch(x0 + 1, y0 + 1);
    let mut out = [0.0; 3];
    for k in 0..3 {
        let top = a[k] + (b[k] - a[k]) * fx;
        let bottom = c[k] + (d[k] - c[k]) * fx;
        out[k] = top + (bottom - top) * fy;
    }
    out
}

/// Resample `src` (read in `src_layout`) into a `dst_w x dst_h` image in `dst_layout`.
/// `supersample` fixes the sub-sample count per axis; `None` picks it per texel (see the
/// module docs).
pub fn resample(
    src: &HdrImage,
    src_layout: Layout,
    dst_layout: Layout,
    dst_w: usize,
    dst_h: usize,
    supersample: Option<u32>,
) -> Result<HdrImage, ErrorKind> {
    src_layout.validate(src.width(), src.height())?;
    dst_layout.validate(dst_w, dst_h)?;
    let halved;
    let src = if supersample.is_none() {
        halved = halve_while_much_finer(src, src_layout, used_texels(dst_layout, dst_w, dst_h));
        halved.as_ref().unwrap_or(src)
    } else {
        src
    };
    Ok(HdrImage::from_fn(dst_w, dst_h, |x, y| {
        average_over_texel(src, src_layout, dst_layout, dst_w, dst_h, x, y, supersample)
    }))
}

/// A cube strip with `face`-texel faces holding `src` (read in `src_layout`, a source at least
/// as fine as the cube) averaged over each cube texel's solid angle, by splatting: every source
/// texel is split into `m x m` sub-texels and each sub-texel's power (radiance x exact solid
/// angle) goes to the cube texel holding its centre; a cube texel is the power it received over
/// the solid angle of the sub-texels it received, so a constant map stays constant and the
/// power is kept to within the sub-texels' quantisation (0.3% for a 64 x 32 map to 16 px
/// faces; sub-texels partition the source, so none is lost or counted twice). `m` is chosen so
/// that the smallest cube texel receives about four sub-texels; a cube texel that receives none (a corner texel
/// smaller than the sub-texel spacing) is filled by [`average_over_texel`]. This is
/// [`resample`]'s box filter computed from the source side: a few sub-texels per source texel
/// instead of 16 sub-samples per covered source texel per output texel.
///
/// With `part` (an image of `src`'s size holding a part of it, e.g. its hot texels) the same
/// pass splats it too: each cube texel of the second image is the part's power it received
/// over the texel's exact solid angle (the part's power is kept exactly: a one-texel sun's
/// would otherwise be off by how its sub-texels fell), and the first image is `src - part`
/// splatted as above plus that, so `cube(src) - cube(part)` is the cube of `src - part`.
// `fx` indexes the column table and names the sub-texel for the generic layouts alike.
#[allow(clippy::needless_range_loop)]
pub fn splat_pair_to_cube_strip(
    src: &HdrImage,
    part: Option<&HdrImage>,
    src_layout: Layout,
    face: usize,
) -> Result<(HdrImage, Option<HdrImage>), ErrorKind> {
    src_layout.validate(src.width(), src.height())?;
    let (w, h) = Layout::CubeStrip.dims_for_size(face);
    let (sw, sh) = (src.width(), src.height());
    let m = subtexels_per_side(src, src_layout, face, 1..=8);
    let (fw, fh) = (sw * m, sh * m);
    // Rows of sub-texels in one band per thread, each splatting into its own accumulator (f32:
    // a cube texel sums a few dozen sub-texels; the accumulators are the pass's memory, and
    // fresh memory costs a page fault per page).
    let bands = rayon::current_num_threads().max(1);
    let rows_per_band = fh.div_ceil(bands);
    // Equirect sub-texels: one sine and cosine per column and per row instead of per sub-texel.
    let equirect = src_layout == Layout::Equirect;
    let strip = Layout::CubeStrip.atlas().expect("a cube layout");
    let columns: Vec<(f32, f32)> = if equirect {
        (0..fw).map(|fx| (((fx as f32 + 0.5) / fw as f32 - 0.5) * std::f32::consts::TAU).sin_cos()).collect()
    } else {
        Vec::new()
    };
    let accumulate = |band: usize| {
        let mut acc = vec![[0.0f32; 4]; w * h];
        let mut part_acc = vec![[0.0f32; 3]; if part.is_some() { w * h } else { 0 }];
        for fy in band * rows_per_band..((band + 1) * rows_per_band).min(fh) {
            let row = equirect.then(|| {
                let (sin_t, cos_t) = ((fy as f32 + 0.5) / fh as f32 * std::f32::consts::PI).sin_cos();
                (sin_t, cos_t, super::equirect::texel_solid_angle(fw, fh, fy))
            });
            for fx in 0..fw {
                let (d, omega) = match row {
                    Some((sin_t, cos_t, omega)) => {
                        let (sin_p, cos_p) = columns[fx];
                        (Vec3::new(sin_t * cos_p, cos_t, sin_t * sin_p), omega)
                    }
                    None => {
                        let Some(d) = src_layout.texel_dir(fw, fh, fx, fy) else { continue };
                        (d, src_layout.texel_solid_angle(fw, fh, fx, fy))
                    }
                };
                if omega <= 0.0 {
                    continue;
                }
                let c = src.get(fx / m, fy / m);
                let (face_of, fuv) = cube::dir_to_face_uv_f64(d.as_dvec3());
                let texel = |t: f64| ((t * face as f64) as usize).min(face - 1);
                let (x, y) = strip.face_texel_to_atlas_texel(face, face_of, texel(fuv.x), texel(fuv.y));
                let omega = omega as f32;
                // The first accumulator sums src - part (no cancellation against a sun's part).
                let pc = part.map_or([0.0; 3], |p| p.get(fx / m, fy / m));
                let a = &mut acc[y * w + x];
                for k in 0..3 {
                    a[k] += (c[k] - pc[k]) * omega;
                }
                a[3] += omega;
                if pc != [0.0; 3] {
                    let pa = &mut part_acc[y * w + x];
                    for k in 0..3 {
                        pa[k] += pc[k] * omega;
                    }
                }
            }
        }
        (acc, part_acc)
    };
    use rayon::prelude::*;
    let mut banded: Vec<_> = (0..bands).into_par_iter().map(accumulate).collect();
    let (mut acc, mut part_acc) = banded.swap_remove(0);
    for (b, pb) in &banded {
        for (x, y) in acc.iter_mut().zip(b) {
            for k in 0..4 {
                x[k] += y[k];
            }
        }
        for (x, y) in part_acc.iter_mut().zip(pb) {
            for k in 0..3 {
                x[k] += y[k];
            }
        }
    }
    // The part over the cube texel's exact solid angle, which keeps its power exactly (a sun
    // texel's sub-texels land on a few cube texels, whose received solid angle can be 10% off
    // their own); the rest over the solid angle received, which keeps a constant constant.
    let part_cube = part.map(|_| {
        HdrImage::from_fn(w, h, |x, y| {
            let pa = part_acc[y * w + x];
            if pa == [0.0; 3] {
                return [0.0; 3];
            }
            let omega = cube::texel_solid_angle(face, x % face, y);
            [0, 1, 2].map(|k| (pa[k] as f64 / omega) as f32)
        })
    });
    let cube = HdrImage::from_fn(w, h, |x, y| {
        let a = acc[y * w + x];
        let p = part_cube.as_ref().map_or([0.0; 3], |pc| pc.get(x, y));
        if a[3] > 0.0 {
            [0, 1, 2].map(|k| (a[k] / a[3]).max(0.0) + p[k])
        } else {
            average_over_texel(src, src_layout, Layout::CubeStrip, w, h, x, y, None)
        }
    });
    Ok((cube, part_cube))
}

/// Sub-texels per side of each source texel when splatting `src` into `face`-texel cube faces:
/// enough that the smallest cube texel (a face corner) receives about four sub-texels of the
/// largest source texel, within `range`.
fn subtexels_per_side(src: &HdrImage, layout: Layout, face: usize, range: std::ops::RangeInclusive<usize>) -> usize {
    let (sw, sh) = (src.width(), src.height());
    let smallest_cube = cube::texel_solid_angle(face, 0, 0);
    let largest_src = (0..sh).map(|y| layout.texel_solid_angle(sw, sh, sw / 2, y)).fold(0.0, f64::max);
    ((4.0 * largest_src / smallest_cube).sqrt().ceil() as usize).clamp(*range.start(), *range.end())
}

/// A cube strip with `face`-texel faces holding a sparse image `part` (read in `src_layout`:
/// a map's few hot texels) splatted as [`splat_pair_to_cube_strip`] splats, visiting only the
/// texels with power: each is split into `m x m` sub-texels (at least 4 x 4, so a sun's
/// texel spreads over the cube texels it overlaps), each sub-texel's power goes to the cube
/// texel holding its centre, and each cube texel is the power it received over its exact solid
/// angle, so the part's power is kept exactly.
#[allow(clippy::needless_range_loop)]
pub fn splat_sparse_to_cube_strip(part: &HdrImage, src_layout: Layout, face: usize) -> Result<HdrImage, ErrorKind> {
    src_layout.validate(part.width(), part.height())?;
    let (w, h) = Layout::CubeStrip.dims_for_size(face);
    let (sw, sh) = (part.width(), part.height());
    let m = subtexels_per_side(part, src_layout, face, 4..=16);
    let (fw, fh) = (sw * m, sh * m);
    let strip = Layout::CubeStrip.atlas().expect("a cube layout");
    let mut acc = vec![[0.0f64; 3]; w * h];
    for y in 0..sh {
        for x in 0..sw {
            let c = part.get(x, y);
            if c == [0.0; 3] {
                continue;
            }
            for fy in y * m..(y + 1) * m {
                for fx in x * m..(x + 1) * m {
                    let Some(d) = src_layout.texel_dir(fw, fh, fx, fy) else { continue };
                    let omega = src_layout.texel_solid_angle(fw, fh, fx, fy);
                    let (face_of, fuv) = cube::dir_to_face_uv_f64(d.as_dvec3());
                    let texel = |t: f64| ((t * face as f64) as usize).min(face - 1);
                    let (cx, cy) = strip.face_texel_to_atlas_texel(face, face_of, texel(fuv.x), texel(fuv.y));
                    let a = &mut acc[cy * w + cx];
                    for k in 0..3 {
                        a[k] += c[k] as f64 * omega;
                    }
                }
            }
        }
    }
    Ok(HdrImage::from_fn(w, h, |x, y| {
        let a = acc[y * w + x];
        if a == [0.0; 3] {
            return [0.0; 3];
        }
        let omega = cube::texel_solid_angle(face, x % face, y);
        [0, 1, 2].map(|k| (a[k] / omega) as f32)
    }))
}

/// The value [`resample`] gives output texel `(x, y)`: the source averaged over the texel's
/// solid angle (see the module docs for the filter and the sub-sample count `supersample`
/// picks or fixes). `src` must already be reduced if [`resample`] would halve it.
#[allow(clippy::too_many_arguments)]
pub fn average_over_texel(
    src: &HdrImage,
    src_layout: Layout,
    dst_layout: Layout,
    dst_w: usize,
    dst_h: usize,
    x: usize,
    y: usize,
    supersample: Option<u32>,
) -> Rgb {
    let src_texel_area = 1.0 / (src.width() * src.height()) as f32;
    let dst_texel_area = 1.0 / (dst_w * dst_h) as f32;
    let centre = Vec2::new((x as f32 + 0.5) / dst_w as f32, (y as f32 + 0.5) / dst_h as f32);
    let Some(centre_dir) = dst_layout.uv_to_dir(centre) else { return [0.0; 3] };
    // Local ratio of output to source texel solid angle.
    let omega_src = src_layout.jacobian(src_layout.dir_to_uv(centre_dir)) * src_texel_area;
    let omega_dst = dst_layout.jacobian(centre) * dst_texel_area;
    let ratio = if omega_src > 0.0 { omega_dst / omega_src } else { f32::INFINITY };
    let downsampling = ratio >= 1.0;
    let k = match supersample {
        Some(k) => k.max(1),
        None if downsampling => ((4.0 * ratio.sqrt()).ceil().min(MAX_AUTO_SUPERSAMPLE as f32) as u32).max(2),
        None => 2,
    };
    let inv_k = 1.0 / k as f32;
    let mut acc = WeightedMean::default();
    for sy in 0..k {
        for sx in 0..k {
            let uv = Vec2::new(
                (x as f32 + (sx as f32 + 0.5) * inv_k) / dst_w as f32,
                (y as f32 + (sy as f32 + 0.5) * inv_k) / dst_h as f32,
            );
            let Some(dir) = dst_layout.uv_to_dir(uv) else { continue };
            let c =
                if downsampling { sample_nearest(src, src_layout, dir) } else { sample_bilinear(src, src_layout, dir) };
            acc.add(c, dst_layout.jacobian(uv) as f64);
        }
    }
    acc.mean()
}

/// Split a cube atlas into its six faces, in KTX2 order, each upright.
pub fn split_faces(atlas_img: &HdrImage, layout: Layout) -> Result<[HdrImage; 6], ErrorKind> {
    let n = layout
        .validate(atlas_img.width(), atlas_img.height())?
        .ok_or_else(|| ErrorKind::Layout(format!("{} is not a cube layout", layout.name())))?;
    let atlas = layout.atlas().expect("cube layout");
    Ok(cube::Face::ALL.map(|face| {
        HdrImage::from_fn(n, n, |i, j| {
            let (x, y) = atlas.face_texel_to_atlas_texel(n, face, i, j);
            atlas_img.get(x, y)
        })
    }))
}

/// Pack six upright faces (KTX2 order, all `n x n`) into a cube atlas.
pub fn join_faces(faces: &[HdrImage; 6], layout: Layout) -> Result<HdrImage, ErrorKind> {
    let atlas = layout.atlas().ok_or_else(|| ErrorKind::Layout(format!("{} is not a cube layout", layout.name())))?;
    let n = faces[0].width();
    if faces.iter().any(|f| f.width() != n || f.height() != n) || n == 0 {
        return Err(ErrorKind::Layout("cube faces must all be square and of one size".into()));
    }
    let mut out = HdrImage::new(atlas.cols * n, atlas.rows * n);
    for face in cube::Face::ALL {
        let src = &faces[face.index()];
        for j in 0..n {
            for i in 0..n {
                let (x, y) = atlas.face_texel_to_atlas_texel(n, face, i, j);
                out.set(x, y, src.get(i, j));
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halving_an_equirect_map_weights_each_texel_by_its_solid_angle() {
        // The per-row weights give what the per-texel table gives, bit for bit, and the map's
        // power (radiance times solid angle) is kept.
        let (w, h) = (16, 10);
        let img = HdrImage::from_fn(w, h, |x, y| {
            let v = ((x * 7 + y * 13) % 11) as f32 * 0.3 + if (x, y) == (5, 0) { 1e6 } else { 0.0 };
            [v, 0.5 * v, 2.0 + y as f32]
        });
        let half = halve(&img, Layout::Equirect);
        let table = Layout::Equirect.texel_solid_angles(w, h);
        for py in 0..h / 2 {
            for px in 0..w / 2 {
                let mut acc = WeightedMean::default();
                for (x, y) in [(2 * px, 2 * py), (2 * px + 1, 2 * py), (2 * px, 2 * py + 1), (2 * px + 1, 2 * py + 1)] {
                    acc.add(img.get(x, y), table[y * w + x]);
                }
                assert_eq!(half.get(px, py).map(f32::to_bits), acc.mean().map(f32::to_bits), "texel {px},{py}");
            }
        }
        let power = |m: &HdrImage| -> f64 {
            let (w, h) = (m.width(), m.height());
            (0..h)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .map(|(x, y)| m.get(x, y)[0] as f64 * crate::mapping::equirect::texel_solid_angle(w, h, y))
                .sum()
        };
        let (before, after) = (power(&img), power(&half));
        assert!((before - after).abs() <= 1e-6 * before, "power {before} -> {after}");
    }
}
