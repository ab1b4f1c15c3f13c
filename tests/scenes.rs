//! Scene files: the shipped scenes parse and validate, bad scenes give clear errors, and the
//! bake plan follows what a scene uses.

use envscope::bake::plan::{plan, SceneNeeds};
use envscope::scene::{Material, Scene};

const SCENES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes");

#[test]
fn shipped_scenes_load() {
    for name in ["balls.json", "grid.json", "furnace.json"] {
        let s = Scene::load(format!("{SCENES}/{name}")).unwrap_or_else(|e| panic!("{e}"));
        assert!(!s.spheres.is_empty(), "{name}");
        assert_eq!(s.materials().len(), s.spheres.len() + s.ground.iter().count());
    }
    let balls = Scene::load(format!("{SCENES}/balls.json")).unwrap();
    assert_eq!(balls.max_depth, 4);
    assert_eq!(balls.materials()[1], Material::Conductor { alpha: 0.05, f0: [1.0; 3] });
    let grid = Scene::load(format!("{SCENES}/grid.json")).unwrap();
    assert!(matches!(grid.materials()[0], Material::Conductor { alpha, .. } if alpha == 0.0));
}

#[test]
fn bad_scenes_are_refused_with_the_reason() {
    let base = std::fs::read_to_string(format!("{SCENES}/balls.json")).unwrap();
    let cases = [
        (base.replace("\"fov\": 40.0", "\"fov\": 190.0"), "fov"),
        (base.replace("\"radius\": 0.6,", "\"radius\": -1,"), "radius"),
        (base.replace("\"alpha\": 0.05", "\"alpha\": 0.05, \"roughness\": 0.2"), "not both"),
        (base.replace("\"max_depth\": 4", "\"max_depth\": 0"), "max_depth"),
        (base.replace("\"width\": 256", "\"width\": 100000"), "image"),
        (base.replace("\"type\": \"diffuse\", \"albedo\": [0.8, 0.8, 0.8]", "\"type\": \"glass\""), "scene JSON"),
        ("{ not json".to_string(), "scene JSON"),
    ];
    for (text, want) in cases {
        let err = Scene::from_json_str(&text).unwrap_err().to_string();
        assert!(err.contains(want), "expected {want:?} in {err:?}");
    }
    let err = Scene::load("/nonexistent/scene.json").unwrap_err().to_string();
    assert!(err.starts_with("/nonexistent/scene.json: "), "{err}");
}

#[test]
fn plan_for_the_balls_scene() {
    let scene = Scene::load(format!("{SCENES}/balls.json")).unwrap();
    let needs = SceneNeeds::from_scene(&scene);
    let p = plan(Some(&needs), 9);
    // alpha 0.05 -> roughness 0.224 -> mip position 1.79 (mips 1, 2); alpha 0.3 -> 0.548 ->
    // 4.38 (mips 4, 5); mip 0 for the visible sky.
    assert_eq!(p.mips_needed, vec![0, 1, 2, 4, 5]);
    assert!(p.lut && p.sh && p.irradiance);
    let furnace = SceneNeeds::from_scene(&Scene::load(format!("{SCENES}/furnace.json")).unwrap());
    let p = plan(Some(&furnace), 9);
    assert_eq!(p.mips_needed, vec![0], "only the visible sky needs mip 0");
    assert!(!p.lut && p.sh);
}
