//! Scene JSON: a pinhole camera, spheres, an optional ground disk and the environment.
//!
//! Schema (extra keys are allowed and ignored):
//! `camera {position, target, up, fov (degrees), fov_axis "x"|"y"}`, `image {width, height}`,
//! `max_depth` (path segments including the camera ray: 1 = what the camera sees directly),
//! `spheres [{center, radius, material}]`, `ground {type: "disk", center, radius, material}`
//! (facing +Y), `env {scale, hide, rotation_y_deg}`. Materials: `{"type": "diffuse", "albedo":
//! [r, g, b]}` and `{"type": "conductor", "alpha": a}` or `"roughness": r` (`alpha = r^2`; 0 is
//! a mirror) with optional `"f0": [r, g, b]` (default `[1, 1, 1]`, no Fresnel loss).
//!
//! `lights [{"type": "sun", "direction": [x, y, z], "angular_diameter_deg": d, "radiance":
//! [r, g, b]}]` (at most [`MAX_LIGHTS`]): disks of uniform radiance at infinity, part of the
//! environment: `direction` (toward the sun, any length) is in the map's frame and turns with
//! `env.rotation_y_deg`, the radiance is scaled by `env.scale`, and `env.hide` hides them from
//! the camera too. `envscope lights --extract` writes them for a map's residual.

use crate::error::{Error, SceneError, WithPath};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub position: [f32; 3],
    pub target: [f32; 3],
    #[serde(default = "default_up")]
    pub up: [f32; 3],
    /// Field of view in degrees along `fov_axis`.
    pub fov: f32,
    #[serde(default)]
    pub fov_axis: FovAxis,
}

fn default_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FovAxis {
    X,
    #[default]
    Y,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageSize {
    pub width: u32,
    pub height: u32,
}

/// A material as written in the file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum MaterialDesc {
    Diffuse {
        albedo: [f32; 3],
    },
    Conductor {
        #[serde(default)]
        alpha: Option<f32>,
        #[serde(default)]
        roughness: Option<f32>,
        #[serde(default = "default_f0")]
        f0: [f32; 3],
    },
}

fn default_f0() -> [f32; 3] {
    [1.0; 3]
}

/// A resolved material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    Diffuse {
        albedo: [f32; 3],
    },
    /// GGX conductor of width `alpha` (0: perfect mirror) with Schlick `f0`.
    Conductor {
        alpha: f32,
        f0: [f32; 3],
    },
}

impl MaterialDesc {
    /// Check the values and resolve `alpha` / `roughness`; errors name the field (`albedo`,
    /// `alpha`, `roughness`, `f0`) for the caller to prefix with where the material sits.
    pub fn resolve(&self) -> Result<Material, SceneError> {
        let unit = |v: &[f32; 3], what: &str| {
            if v.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c)) {
                Ok(*v)
            } else {
                Err(SceneError::field(what, format!("{v:?} must be finite and in [0, 1]")))
            }
        };
        match self {
            MaterialDesc::Diffuse { albedo } => Ok(Material::Diffuse { albedo: unit(albedo, "albedo")? }),
            MaterialDesc::Conductor { alpha, roughness, f0 } => {
                let alpha = match (alpha, roughness) {
                    (Some(a), None) => {
                        if !(a.is_finite() && (0.0..=1.0).contains(a)) {
                            return Err(SceneError::field("alpha", format!("{a} must be in [0, 1]")));
                        }
                        *a
                    }
                    (None, Some(r)) => {
                        // Checked on roughness itself: its square would hide a negative value.
                        if !(r.is_finite() && (0.0..=1.0).contains(r)) {
                            return Err(SceneError::field("roughness", format!("{r} must be in [0, 1]")));
                        }
                        r * r
                    }
                    (Some(_), Some(_)) => {
                        return Err(SceneError::field("", "conductor: give \"alpha\" or \"roughness\", not both"))
                    }
                    (None, None) => return Err(SceneError::field("", "conductor needs \"alpha\" or \"roughness\"")),
                };
                Ok(Material::Conductor { alpha, f0: unit(f0, "f0")? })
            }
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SphereDesc {
    pub center: [f32; 3],
    pub radius: f32,
    pub material: MaterialDesc,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundDesc {
    #[serde(rename = "type")]
    pub kind: String,
    pub center: [f32; 3],
    pub radius: f32,
    pub material: MaterialDesc,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvDesc {
    #[serde(default = "one")]
    pub scale: f32,
    #[serde(default)]
    pub hide: bool,
    #[serde(default)]
    pub rotation_y_deg: f32,
}

fn one() -> f32 {
    1.0
}

impl Default for EnvDesc {
    fn default() -> Self {
        EnvDesc { scale: 1.0, hide: false, rotation_y_deg: 0.0 }
    }
}

/// A disk light at infinity (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SunDesc {
    pub direction: [f32; 3],
    pub angular_diameter_deg: f32,
    pub radiance: [f32; 3],
}

impl SunDesc {
    /// `1 - cos` of the disk's half-angle, as `2 sin^2(half / 2)` in f64 so that a
    /// 0.01-degree sun keeps its digits (the tracer and the bake both read it).
    pub fn one_minus_cos(&self) -> f64 {
        let half = (0.5 * self.angular_diameter_deg as f64).to_radians();
        2.0 * (0.5 * half).sin().powi(2)
    }
}

/// A light of the scene as written.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum LightDesc {
    Sun(SunDesc),
}

/// Most lights a scene may hold (the GPU tracer keeps them in its uniform block).
pub const MAX_LIGHTS: usize = 8;
/// Smallest sun a scene may hold, in degrees (the real sun is 0.53).
pub const MIN_SUN_DIAMETER_DEG: f32 = 0.01;

/// Scene lights from a JSON file: an object with `scene_lights` (the `lights.json` that
/// `envscope lights --extract` writes) or `lights`, or a bare array.
pub fn load_lights(path: impl AsRef<Path>) -> Result<Vec<LightDesc>, Error> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).with_path(path)?;
    lights_from_json_str(&text).with_path(path)
}

/// See [`load_lights`].
pub fn lights_from_json_str(text: &str) -> Result<Vec<LightDesc>, SceneError> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| SceneError::Json(e.to_string()))?;
    let list = match &value {
        serde_json::Value::Array(_) => value.clone(),
        serde_json::Value::Object(o) => {
            o.get("scene_lights").or_else(|| o.get("lights")).cloned().ok_or_else(|| {
                SceneError::field("", "expected \"scene_lights\" (from envscope lights --extract) or \"lights\"")
            })?
        }
        _ => return Err(SceneError::field("", "expected an array of lights or an object with \"scene_lights\"")),
    };
    serde_json::from_value(list).map_err(|e| SceneError::field("scene_lights", e.to_string()))
}

/// The scenes shipped in `assets/scenes`, embedded so the app and tests need no files:
/// `(name, JSON)`.
pub const BUILTIN: [(&str, &str); 3] = [
    ("balls", include_str!("../assets/scenes/balls.json")),
    ("grid", include_str!("../assets/scenes/grid.json")),
    ("furnace", include_str!("../assets/scenes/furnace.json")),
];

/// A scene file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub camera: Camera,
    pub image: ImageSize,
    pub max_depth: u32,
    #[serde(default)]
    pub spheres: Vec<SphereDesc>,
    #[serde(default)]
    pub ground: Option<GroundDesc>,
    #[serde(default)]
    pub env: EnvDesc,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lights: Vec<LightDesc>,
}

/// Largest image edge a scene may ask for.
pub const MAX_IMAGE_EDGE: u32 = 16384;

impl Scene {
    /// Parse and validate scene JSON.
    pub fn from_json_str(text: &str) -> Result<Scene, SceneError> {
        let scene: Scene = serde_json::from_str(text).map_err(|e| SceneError::Json(e.to_string()))?;
        scene.validate()?;
        Ok(scene)
    }

    /// One of the [`BUILTIN`] scenes by name.
    pub fn builtin(name: &str) -> Option<Scene> {
        BUILTIN
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, text)| Scene::from_json_str(text).expect("built-in scenes are valid"))
    }

    pub fn load(path: impl AsRef<Path>) -> Result<Scene, Error> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).with_path(path)?;
        Scene::from_json_str(&text).with_path(path)
    }

    fn validate(&self) -> Result<(), SceneError> {
        let finite = |v: &[f32; 3], at: &str| {
            if v.iter().all(|c| c.is_finite()) {
                Ok(())
            } else {
                Err(SceneError::field(at, format!("{v:?} is not finite")))
            }
        };
        let c = &self.camera;
        finite(&c.position, "camera.position")?;
        finite(&c.target, "camera.target")?;
        finite(&c.up, "camera.up")?;
        if c.position == c.target {
            return Err(SceneError::field("camera", "camera.position equals camera.target"));
        }
        if !(c.fov > 0.0 && c.fov < 180.0) {
            return Err(SceneError::field("camera.fov", format!("{} must be in (0, 180) degrees", c.fov)));
        }
        if self.image.width == 0
            || self.image.height == 0
            || self.image.width > MAX_IMAGE_EDGE
            || self.image.height > MAX_IMAGE_EDGE
        {
            return Err(SceneError::field(
                "image",
                format!(
                    "{}x{} must be between 1 and {MAX_IMAGE_EDGE} on each side",
                    self.image.width, self.image.height
                ),
            ));
        }
        if self.max_depth == 0 {
            return Err(SceneError::field("max_depth", "must be at least 1 (the camera ray)"));
        }
        for (i, s) in self.spheres.iter().enumerate() {
            finite(&s.center, &format!("spheres[{i}].center"))?;
            if !(s.radius.is_finite() && s.radius > 0.0) {
                return Err(SceneError::field(
                    format!("spheres[{i}].radius"),
                    format!("{} must be positive", s.radius),
                ));
            }
            s.material.resolve().map_err(|e| e.within(&format!("spheres[{i}].material")))?;
        }
        if let Some(g) = &self.ground {
            if g.kind != "disk" {
                return Err(SceneError::field("ground.type", format!("{:?}: only \"disk\" is supported", g.kind)));
            }
            finite(&g.center, "ground.center")?;
            if !(g.radius.is_finite() && g.radius > 0.0) {
                return Err(SceneError::field("ground.radius", format!("{} must be positive", g.radius)));
            }
            g.material.resolve().map_err(|e| e.within("ground.material"))?;
        }
        if !(self.env.scale.is_finite() && self.env.scale >= 0.0 && self.env.rotation_y_deg.is_finite()) {
            return Err(SceneError::field("env", "scale must be finite and >= 0, rotation_y_deg finite"));
        }
        if self.lights.len() > MAX_LIGHTS {
            return Err(SceneError::field("lights", format!("{} lights: at most {MAX_LIGHTS}", self.lights.len())));
        }
        for (i, LightDesc::Sun(sun)) in self.lights.iter().enumerate() {
            let at = |f: &str| format!("lights[{i}].{f}");
            finite(&sun.direction, &at("direction"))?;
            if sun.direction.iter().map(|c| c * c).sum::<f32>() <= 1e-12 {
                return Err(SceneError::field(at("direction"), "must not be zero"));
            }
            let d = sun.angular_diameter_deg;
            if !(d.is_finite() && (MIN_SUN_DIAMETER_DEG..=180.0).contains(&d)) {
                return Err(SceneError::field(
                    at("angular_diameter_deg"),
                    format!("{d} must be in [{MIN_SUN_DIAMETER_DEG}, 180] degrees"),
                ));
            }
            if !sun.radiance.iter().all(|c| c.is_finite() && *c >= 0.0) {
                return Err(SceneError::field(at("radiance"), format!("{:?} must be finite and >= 0", sun.radiance)));
            }
        }
        Ok(())
    }

    /// Add `lights` and validate the result (at most [`MAX_LIGHTS`], each valid).
    pub fn add_lights(&mut self, lights: Vec<LightDesc>) -> Result<(), SceneError> {
        let before = self.lights.len();
        self.lights.extend(lights);
        if let Err(e) = self.validate() {
            self.lights.truncate(before);
            return Err(e);
        }
        Ok(())
    }

    /// The scene's sun lights.
    pub fn suns(&self) -> Vec<SunDesc> {
        self.lights.iter().map(|LightDesc::Sun(s)| *s).collect()
    }

    /// Every material in the scene, resolved (validated on load, so this cannot fail then).
    pub fn materials(&self) -> Vec<Material> {
        self.spheres
            .iter()
            .map(|s| &s.material)
            .chain(self.ground.iter().map(|g| &g.material))
            .filter_map(|m| m.resolve().ok())
            .collect()
    }
}
