//! Sphere-to-image mappings and the image layouts built on them.
//!
//! Every layout maps a whole image to `uv in [0,1]^2` with `v = 0` on the top row and texel
//! `(x, y)` of a `W x H` image centred at `((x+0.5)/W, (y+0.5)/H)`. World axes are right-handed
//! with +Y up. Each submodule states its own conventions once:
//! [`equirect`] (lat-long), [`cube`] (faces and atlases), [`octahedral`] (standard and
//! equal-area). [`resample`] converts between layouts with supersampled filtering.

pub mod cube;
pub mod equirect;
pub mod octahedral;
pub mod resample;

use crate::error::ErrorKind;
use cube::CubeAtlas;
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// How a single image covers the sphere.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// Latitude-longitude, any aspect ratio (2:1 is usual).
    Equirect,
    /// Horizontal cross, 4:3.
    CubeCross,
    /// Vertical cross, 3:4.
    CubeVcross,
    /// Six faces side by side, 6:1.
    CubeStrip,
    /// Six faces stacked, 1:6.
    CubeVstrip,
    /// Standard octahedral, square.
    Octahedral,
    /// Equal-area octahedral (Clarberg 2008), square.
    EqualArea,
}

impl Layout {
    pub const ALL: [Layout; 7] = [
        Layout::Equirect,
        Layout::CubeCross,
        Layout::CubeVcross,
        Layout::CubeStrip,
        Layout::CubeVstrip,
        Layout::Octahedral,
        Layout::EqualArea,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Layout::Equirect => "equirect",
            Layout::CubeCross => "cube-cross",
            Layout::CubeVcross => "cube-vcross",
            Layout::CubeStrip => "cube-strip",
            Layout::CubeVstrip => "cube-vstrip",
            Layout::Octahedral => "octahedral",
            Layout::EqualArea => "equal-area",
        }
    }

    /// Layout implied by the aspect ratio: 4:3 and 3:4 crosses, 6:1 and 1:6 strips, and
    /// equirect for everything else (2:1 and the unusual ratios alike). Square images are read
    /// as equirect too: octahedral input must be named with `--layout`, since a square alone
    /// cannot tell the standard and equal-area maps apart.
    pub fn detect(width: usize, height: usize) -> Layout {
        let (w, h) = (width as u64, height as u64);
        if w * 3 == h * 4 && w % 4 == 0 {
            Layout::CubeCross
        } else if w * 4 == h * 3 && w % 3 == 0 {
            Layout::CubeVcross
        } else if w == h * 6 {
            Layout::CubeStrip
        } else if h == w * 6 {
            Layout::CubeVstrip
        } else {
            Layout::Equirect
        }
    }

    pub fn atlas(self) -> Option<CubeAtlas> {
        match self {
            Layout::CubeCross => Some(CubeAtlas::HORIZONTAL_CROSS),
            Layout::CubeVcross => Some(CubeAtlas::VERTICAL_CROSS),
            Layout::CubeStrip => Some(CubeAtlas::HORIZONTAL_STRIP),
            Layout::CubeVstrip => Some(CubeAtlas::VERTICAL_STRIP),
            _ => None,
        }
    }

    pub fn is_cube(self) -> bool {
        self.atlas().is_some()
    }

    /// Check that a `width x height` image can hold this layout; returns the cube face size
    /// for cube layouts.
    pub fn validate(self, width: usize, height: usize) -> Result<Option<usize>, ErrorKind> {
        if width == 0 || height == 0 {
            return Err(ErrorKind::ZeroSize { width: width as u64, height: height as u64 });
        }
        match self {
            Layout::Equirect => Ok(None),
            Layout::Octahedral | Layout::EqualArea => {
                if width == height {
                    Ok(None)
                } else {
                    Err(ErrorKind::Layout(format!("{} needs a square image, got {width}x{height}", self.name())))
                }
            }
            _ => {
                let atlas = self.atlas().expect("cube layout");
                let n = width / atlas.cols;
                if n > 0 && n * atlas.cols == width && n * atlas.rows == height {
                    Ok(Some(n))
                } else {
                    Err(ErrorKind::Layout(format!(
                        "{} needs a {}:{} image of square faces, got {width}x{height}",
                        self.name(),
                        atlas.cols,
                        atlas.rows
                    )))
                }
            }
        }
    }

    /// Output dimensions for a `--size N`: the width for equirect (height N/2, at least 1),
    /// the face edge for cube layouts, the edge for octahedral ones.
    pub fn dims_for_size(self, size: usize) -> (usize, usize) {
        match self.atlas() {
            Some(a) => (a.cols * size, a.rows * size),
            None if self == Layout::Equirect => (size, (size / 2).max(1)),
            None => (size, size),
        }
    }

    /// Unit direction at image uv; `None` where the layout has no texel (unused cross cells).
    pub fn uv_to_dir(self, uv: Vec2) -> Option<Vec3> {
        match self {
            Layout::Equirect => Some(equirect::uv_to_dir(uv)),
            Layout::Octahedral => Some(octahedral::uv_to_dir(uv)),
            Layout::EqualArea => Some(octahedral::equal_area_uv_to_dir(uv)),
            _ => {
                let (face, fuv) = self.atlas().expect("cube layout").atlas_uv_to_face_uv(uv)?;
                Some(cube::face_uv_to_dir(face, fuv))
            }
        }
    }

    /// f64 twin of [`Layout::uv_to_dir`], for samplers that must land in the texel they chose.
    pub fn uv_to_dir_f64(self, uv: glam::DVec2) -> Option<glam::DVec3> {
        match self {
            Layout::Equirect => Some(equirect::uv_to_dir_f64(uv.x, uv.y)),
            Layout::Octahedral => Some(octahedral::uv_to_dir_f64(uv)),
            Layout::EqualArea => Some(octahedral::equal_area_uv_to_dir_f64(uv)),
            _ => {
                let (face, fuv) = self.atlas().expect("cube layout").atlas_uv_to_face_uv_f64(uv)?;
                Some(cube::face_uv_to_dir_f64(face, fuv.x, fuv.y))
            }
        }
    }

    /// f64 twin of [`Layout::dir_to_uv`].
    pub fn dir_to_uv_f64(self, d: glam::DVec3) -> glam::DVec2 {
        match self {
            Layout::Equirect => equirect::dir_to_uv_f64(d),
            Layout::Octahedral => octahedral::dir_to_uv_f64(d),
            Layout::EqualArea => octahedral::equal_area_dir_to_uv_f64(d),
            _ => {
                let (face, fuv) = cube::dir_to_face_uv_f64(d);
                self.atlas().expect("cube layout").face_uv_to_atlas_uv_f64(face, fuv)
            }
        }
    }

    /// Image uv of a direction (non-zero).
    pub fn dir_to_uv(self, d: Vec3) -> Vec2 {
        match self {
            Layout::Equirect => equirect::dir_to_uv(d),
            Layout::Octahedral => octahedral::dir_to_uv(d),
            Layout::EqualArea => octahedral::equal_area_dir_to_uv(d),
            _ => {
                let (face, fuv) = cube::dir_to_face_uv(d);
                self.atlas().expect("cube layout").face_uv_to_atlas_uv(face, fuv)
            }
        }
    }

    /// Solid angle per unit image-uv area at `uv` (0 in unused cross cells).
    pub fn jacobian(self, uv: Vec2) -> f32 {
        match self {
            Layout::Equirect => equirect::jacobian(uv),
            Layout::Octahedral => octahedral::jacobian(uv),
            Layout::EqualArea => octahedral::equal_area_jacobian(uv),
            _ => {
                let atlas = self.atlas().expect("cube layout");
                match atlas.atlas_uv_to_face_uv(uv) {
                    // A face covers 1/(cols rows) of the image's uv area.
                    Some((_, fuv)) => cube::jacobian(fuv) * (atlas.cols * atlas.rows) as f32,
                    None => 0.0,
                }
            }
        }
    }

    /// Exact solid angle of texel `(x, y)` of a `width x height` image in this layout (0 in
    /// unused cross cells). The image must pass [`Layout::validate`].
    pub fn texel_solid_angle(self, width: usize, height: usize, x: usize, y: usize) -> f64 {
        match self {
            Layout::Equirect => equirect::texel_solid_angle(width, height, y),
            Layout::Octahedral => octahedral::texel_solid_angle(width, height, x, y),
            Layout::EqualArea => octahedral::equal_area_texel_solid_angle(width, height),
            _ => {
                let atlas = self.atlas().expect("cube layout");
                let n = width / atlas.cols;
                match atlas.atlas_texel_to_face_texel(n, x, y) {
                    Some((_, i, j)) => cube::texel_solid_angle(n, i, j),
                    None => 0.0,
                }
            }
        }
    }

    /// [`Layout::texel_solid_angle`] of every texel of a `width x height` image, row by row:
    /// for cube layouts one face's table is computed and placed six times, for equirect one
    /// value per row, so callers that visit every texel pay a fraction of the per-texel cost.
    pub fn texel_solid_angles(self, width: usize, height: usize) -> Vec<f64> {
        match (self, self.atlas()) {
            (Layout::Equirect, _) => {
                // Rows filled in parallel, without a division per texel: 268 MB at 8192 x 4096.
                use rayon::prelude::*;
                let mut out: Vec<f64> = crate::alloc::zeroed_vec(width * height);
                out.par_chunks_mut(width.max(1))
                    .enumerate()
                    .for_each(|(y, row)| row.fill(equirect::texel_solid_angle(width, height, y)));
                out
            }
            (_, Some(atlas)) => {
                let n = width / atlas.cols;
                let face: Vec<f64> = (0..n * n).map(|i| cube::texel_solid_angle(n, i % n, i / n)).collect();
                let mut out = vec![0.0; width * height];
                for y in 0..height {
                    for x in 0..width {
                        if let Some((_, i, j)) = atlas.atlas_texel_to_face_texel(n, x, y) {
                            // Faces are symmetric, so every face shares one table whatever its
                            // orientation in the atlas.
                            out[y * width + x] = face[j * n + i];
                        }
                    }
                }
                out
            }
            _ => (0..width * height).map(|i| self.texel_solid_angle(width, height, i % width, i / width)).collect(),
        }
    }

    /// Direction through the centre of texel `(x, y)`; `None` in unused cross cells.
    pub fn texel_dir(self, width: usize, height: usize, x: usize, y: usize) -> Option<Vec3> {
        let uv = Vec2::new((x as f32 + 0.5) / width as f32, (y as f32 + 0.5) / height as f32);
        self.uv_to_dir(uv)
    }

    /// The texel of a `width x height` image in this layout that contains direction `d`
    /// (classified in f64; equirect through the fast exact path of [`equirect::dir_to_texel`]).
    pub fn texel_of_dir(self, width: usize, height: usize, d: Vec3) -> (usize, usize) {
        let texel = |t: f64, n: usize| ((t * n as f64).max(0.0) as usize).min(n - 1);
        match self.atlas() {
            None if self == Layout::Equirect => equirect::dir_to_texel(d, width, height),
            None => {
                let uv = self.dir_to_uv_f64(d.as_dvec3());
                (texel(uv.x, width), texel(uv.y, height))
            }
            Some(atlas) => {
                let n = width / atlas.cols;
                let (face, fuv) = cube::dir_to_face_uv_f64(d.as_dvec3());
                atlas.face_texel_to_atlas_texel(n, face, texel(fuv.x, n), texel(fuv.y, n))
            }
        }
    }

    /// Per-texel solid angles of a whole image, row-major. Equirect rows share one value, so
    /// callers that only need equirect can use [`equirect::texel_solid_angle`] directly.
    pub fn solid_angles(self, width: usize, height: usize) -> Vec<f64> {
        use rayon::prelude::*;
        let mut out = vec![0.0; width * height];
        out.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                *o = self.texel_solid_angle(width, height, x, y);
            }
        });
        out
    }
}

impl fmt::Display for Layout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Layout {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Layout::ALL.into_iter().find(|l| l.name() == s).ok_or_else(|| {
            let names: Vec<_> = Layout::ALL.iter().map(|l| l.name()).collect();
            format!("unknown layout {s:?}; expected one of {}", names.join(", "))
        })
    }
}
