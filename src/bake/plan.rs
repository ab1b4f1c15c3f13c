//! What a scene needs baked, and why the rest is left out.
//!
//! Input is the scene JSON of the tracer (`spheres[].material`, `ground.material`,
//! `env.hide`) or a plain list of materials (`[{"type": "conductor", "roughness": 0.3}, ...]`).
//! Materials: `diffuse` (needs irradiance and SH), `conductor` with `alpha` or `roughness`
//! (`alpha = roughness^2`; `alpha = 0` is a mirror). Rules: irradiance and SH only if a diffuse
//! material exists; specular mips and the BRDF LUT only if a glossy conductor exists, and then
//! only the mips its roughness falls between (a roughness `r` sits at mip position
//! `r (M - 1)`, so its two neighbours); mip 0 only if a mirror or a visible sky needs it (or a
//! roughness next to it). Without a scene everything is baked.

use crate::error::SceneError;
use crate::scene::{Material as SceneMaterial, MaterialDesc, Scene};
use serde::Serialize;
use serde_json::Value;

/// A product of the bake. Written (in plan.json, reports, the app) as its name:
/// `specular mip 3`, `brdf LUT`, `SH9 irradiance`, `irradiance cube`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Product {
    SpecularMip(usize),
    BrdfLut,
    Sh9,
    IrradianceCube,
}

impl std::fmt::Display for Product {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Product::SpecularMip(m) => write!(f, "specular mip {m}"),
            Product::BrdfLut => f.write_str("brdf LUT"),
            Product::Sh9 => f.write_str("SH9 irradiance"),
            Product::IrradianceCube => f.write_str("irradiance cube"),
        }
    }
}

impl Serialize for Product {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// One product of the bake and whether it is made.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlanEntry {
    pub product: Product,
    pub needed: bool,
    pub reason: String,
}

impl Plan {
    /// The entry of `product` (every product of the chain has one).
    pub fn entry(&self, product: Product) -> Option<&PlanEntry> {
        self.entries.iter().find(|e| e.product == product)
    }
}

/// The plan for one bake.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Plan {
    pub entries: Vec<PlanEntry>,
    /// Mip levels of the specular chain that are baked.
    pub mips_needed: Vec<usize>,
    pub mip_count: usize,
    pub lut: bool,
    pub sh: bool,
    pub irradiance: bool,
}

/// A material as far as baking cares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    Diffuse,
    /// GGX conductor with width `alpha` (0: mirror).
    Conductor {
        alpha: f32,
    },
}

/// What a scene uses.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneNeeds {
    pub materials: Vec<Material>,
    pub sky_visible: bool,
}

/// A materials-list entry, with the same rules as a scene's materials
/// ([`crate::scene::MaterialDesc::resolve`]).
fn parse_material(v: &Value) -> Result<Material, SceneError> {
    let mut v = v.clone();
    // A plan needs no colour: a diffuse entry may leave its albedo out.
    if let Some(o) = v.as_object_mut().filter(|o| o.get("type").and_then(Value::as_str) == Some("diffuse")) {
        o.entry("albedo").or_insert(serde_json::json!([0.5, 0.5, 0.5]));
    }
    let desc: MaterialDesc = serde_json::from_value(v).map_err(|e| SceneError::field("", e.to_string()))?;
    Ok(match desc.resolve()? {
        SceneMaterial::Diffuse { .. } => Material::Diffuse,
        SceneMaterial::Conductor { alpha, .. } => Material::Conductor { alpha },
    })
}

impl SceneNeeds {
    /// Parse a scene JSON object (validated as a [`Scene`]) or a materials list.
    pub fn from_json(v: &Value) -> Result<SceneNeeds, SceneError> {
        if let Some(list) = v.as_array() {
            let materials = list
                .iter()
                .enumerate()
                .map(|(i, m)| parse_material(m).map_err(|e| e.within(&format!("materials[{i}]"))))
                .collect::<Result<_, _>>()?;
            return Ok(SceneNeeds { materials, sky_visible: false });
        }
        let scene = Scene::from_json_str(&v.to_string())?;
        Ok(SceneNeeds::from_scene(&scene))
    }

    /// What a tracer scene uses.
    pub fn from_scene(scene: &Scene) -> SceneNeeds {
        let materials = scene
            .materials()
            .into_iter()
            .map(|m| match m {
                SceneMaterial::Diffuse { .. } => Material::Diffuse,
                SceneMaterial::Conductor { alpha, .. } => Material::Conductor { alpha },
            })
            .collect();
        SceneNeeds { materials, sky_visible: !scene.env.hide }
    }
}

/// Plan a bake of a `mip_count`-level chain for `scene` (None: bake everything).
pub fn plan(scene: Option<&SceneNeeds>, mip_count: usize) -> Plan {
    let mut entries = Vec::new();
    let Some(scene) = scene else {
        for m in 0..mip_count {
            entries.push(PlanEntry {
                product: Product::SpecularMip(m),
                needed: true,
                reason: "no scene given: everything is baked".into(),
            });
        }
        for product in [Product::BrdfLut, Product::Sh9, Product::IrradianceCube] {
            entries.push(PlanEntry { product, needed: true, reason: "no scene given: everything is baked".into() });
        }
        return Plan {
            entries,
            mips_needed: (0..mip_count).collect(),
            mip_count,
            lut: true,
            sh: true,
            irradiance: true,
        };
    };
    let diffuse = scene.materials.contains(&Material::Diffuse);
    let glossy: Vec<f32> = scene
        .materials
        .iter()
        .filter_map(|m| match *m {
            Material::Conductor { alpha } if alpha > 0.0 => Some(alpha.sqrt()),
            _ => None,
        })
        .collect();
    let mirror = scene.materials.iter().any(|m| matches!(m, Material::Conductor { alpha } if *alpha == 0.0));
    let mut why: Vec<Vec<String>> = vec![Vec::new(); mip_count];
    for &r in &glossy {
        let pos = r * (mip_count.saturating_sub(1)) as f32;
        let (lo, hi) = (pos.floor() as usize, (pos.ceil() as usize).min(mip_count - 1));
        for m in [lo, hi] {
            let reason = format!("roughness {r:.3} interpolates between mips {lo} and {hi}");
            if !why[m].contains(&reason) {
                why[m].push(reason);
            }
        }
    }
    if mirror && mip_count > 0 {
        why[0].push("a mirror (alpha 0) reflects the sharp environment".into());
    }
    if scene.sky_visible && mip_count > 0 {
        why[0].push("the sky is visible to the camera".into());
    }
    let mut mips_needed = Vec::new();
    for (m, reasons) in why.iter().enumerate() {
        let needed = !reasons.is_empty();
        if needed {
            mips_needed.push(m);
        }
        let reason = if needed {
            reasons.join("; ")
        } else if glossy.is_empty() && m > 0 {
            "no glossy material".to_string()
        } else {
            "no material's roughness is near this level".to_string()
        };
        entries.push(PlanEntry { product: Product::SpecularMip(m), needed, reason });
    }
    let lut = !glossy.is_empty();
    entries.push(PlanEntry {
        product: Product::BrdfLut,
        needed: lut,
        reason: if lut { "glossy conductors use the split sum".into() } else { "no glossy material".into() },
    });
    for product in [Product::Sh9, Product::IrradianceCube] {
        entries.push(PlanEntry {
            product,
            needed: diffuse,
            reason: if diffuse {
                "a diffuse material is lit by irradiance".into()
            } else {
                "no diffuse material".into()
            },
        });
    }
    Plan { entries, mips_needed, mip_count, lut, sh: diffuse, irradiance: diffuse }
}
