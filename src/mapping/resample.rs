//! Conversion between layouts with supersampled filtering.
//!
//! Each output texel averages `k x k` stratified sub-samples of its uv footprint, each weighted
//! by the output layout's solid-angle Jacobian, so the value is the radiance averaged over the
//! texel's solid angle and total power carries over. The source is read bilinearly: periodic in
//! u for equirect (clamped at the poles), mirrored across the border of octahedral maps (which
//! is how their edges wrap), clamped at face edges for cube atlases.

use super::{cube, Layout};
use crate::error::ErrorKind;
use crate::image::{HdrImage, Rgb};
use glam::{Vec2, Vec3};

/// Largest supersampling factor per axis chosen automatically.
pub const MAX_AUTO_SUPERSAMPLE: u32 = 16;

/// Texels of the image that carry data (cube atlases leave cells unused).
fn used_texels(layout: Layout, w: usize, h: usize) -> f64 {
    match layout.atlas() {
        Some(a) => {
            let n = w / a.cols;
            6.0 * (n * n) as f64
        }
        None => (w * h) as f64,
    }
}

/// The supersampling factor per axis: enough sub-samples that each source texel under an
/// output texel is seen about twice per axis, at least 2, at most [`MAX_AUTO_SUPERSAMPLE`].
pub fn auto_supersample(src_layout: Layout, src_w: usize, src_h: usize, dst_layout: Layout, dst_w: usize, dst_h: usize) -> u32 {
    let ratio = used_texels(src_layout, src_w, src_h) / used_texels(dst_layout, dst_w, dst_h);
    ((2.0 * ratio.sqrt()).ceil() as u32).clamp(2, MAX_AUTO_SUPERSAMPLE)
}

/// Bilinear read of `img` (in `layout`) in direction `d`.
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
/// `supersample` is the sub-sample count per axis (`None`: [`auto_supersample`]).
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
    let k = supersample
        .unwrap_or_else(|| auto_supersample(src_layout, src.width(), src.height(), dst_layout, dst_w, dst_h))
        .max(1);
    let inv_k = 1.0 / k as f32;
    Ok(HdrImage::from_fn(dst_w, dst_h, |x, y| {
        let mut sum = [0.0f64; 3];
        let mut weight = 0.0f64;
        for sy in 0..k {
            for sx in 0..k {
                let uv = Vec2::new(
                    (x as f32 + (sx as f32 + 0.5) * inv_k) / dst_w as f32,
                    (y as f32 + (sy as f32 + 0.5) * inv_k) / dst_h as f32,
                );
                let Some(dir) = dst_layout.uv_to_dir(uv) else { continue };
                let j = dst_layout.jacobian(uv) as f64;
                let c = sample_bilinear(src, src_layout, dir);
                for ch in 0..3 {
                    sum[ch] += c[ch] as f64 * j;
                }
                weight += j;
            }
        }
        if weight > 0.0 {
            sum.map(|s| (s / weight) as f32)
        } else {
            [0.0; 3]
        }
    }))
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
    let atlas = layout
        .atlas()
        .ok_or_else(|| ErrorKind::Layout(format!("{} is not a cube layout", layout.name())))?;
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
