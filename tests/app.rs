//! The real app driven through egui_kittest: panels open, exposure and tone map change what is
//! drawn, samples are drawn and checked, a broken file leaves the loaded map in place, and
//! each panel's rendering (wgpu, lavapipe in CI) matches its snapshot (`UPDATE_SNAPSHOTS=1`
//! refreshes them).
#![cfg(feature = "gui")]

mod support;

use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use envscope::app::{AppOptions, Command, EnvscopeApp, PanelId, Settings};
use std::time::{Duration, Instant};

fn harness(opts: AppOptions) -> Harness<'static, EnvscopeApp> {
    let mut app = EnvscopeApp::new(Settings::default(), &opts, None);
    app.shared.stable_for_snapshots = true;
    Harness::builder()
        .with_size(eframe::egui::Vec2::new(1100.0, 700.0))
        .wgpu()
        .build_ui_state(|ui, app: &mut EnvscopeApp| app.ui(ui), app)
}

/// Step until background work is done (bounded).
fn settle(h: &mut Harness<'static, EnvscopeApp>) {
    let t0 = Instant::now();
    loop {
        h.step();
        if !h.state().busy() && !h.state().has_pending() {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "background work did not finish");
        std::thread::sleep(Duration::from_millis(10));
    }
    for _ in 0..3 {
        h.step();
    }
}

fn gpu_available() -> bool {
    let ok = envscope::gpu::Context::new().is_ok();
    if !ok && std::env::var_os("ENVSCOPE_REQUIRE_GPU").is_none() {
        eprintln!("skipping app test: no GPU adapter for the wgpu renderer");
    } else if !ok {
        panic!("ENVSCOPE_REQUIRE_GPU is set but no adapter was found");
    }
    ok
}

fn mean_brightness(img: &image::RgbaImage) -> f64 {
    img.pixels().map(|p| (p.0[0] as f64 + p.0[1] as f64 + p.0[2] as f64) / 3.0).sum::<f64>()
        / (img.width() * img.height()) as f64
}

#[test]
fn panels_open_and_show_their_content() {
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    assert!(h.state().shared.map.as_ref().is_some_and(|m| m.name.contains("embedded")));
    h.get_by_label("PDF").click();
    settle(&mut h);
    assert_eq!(h.state().shown, PanelId::Pdf);
    let pdf = h.state().panels.pdf.result.as_ref().expect("the pdf panel builds the pdf");
    assert!(!pdf.top.is_empty() && pdf.top[0].2 > 0.0);
    h.snapshot("pdf");
    h.get_by_label("Samples").click();
    settle(&mut h);
    assert_eq!(h.state().shown, PanelId::Samples);
    h.get_by_label("Draw 16384 samples").click();
    settle(&mut h);
    let s = h.state().panels.samples.result.as_ref().expect("samples drawn");
    assert_eq!(s.n, 16384);
    assert!(s.chi2.pass, "chi-square of env on the default map: p = {}", s.chi2.p_value);
    assert_eq!(s.estimates.len(), 4);
    h.snapshot("samples");
    h.get_by_label("Viewer").click();
    settle(&mut h);
    h.snapshot("viewer");
}

#[test]
fn exposure_and_tone_map_change_the_picture() {
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    let before = mean_brightness(&h.render().unwrap());
    let mut look = h.state().shared.look;
    look.ev = 3.0;
    h.state_mut().push(Command::SetLook(look));
    settle(&mut h);
    let brighter = mean_brightness(&h.render().unwrap());
    assert!(brighter > before + 5.0, "EV +3 should brighten the view: {before:.1} -> {brighter:.1}");
    look.tonemap = envscope::tonemap::ToneMap::FalseColour;
    h.state_mut().push(Command::SetLook(look));
    settle(&mut h);
    let false_colour = mean_brightness(&h.render().unwrap());
    assert!((false_colour - brighter).abs() > 1.0, "switching tone map changes the picture");
    for p in envscope::model::display::Projection::ALL {
        h.state_mut().push(Command::SetProjection(p));
        settle(&mut h);
        assert_eq!(h.state().panels.viewer.settings.projection, p);
    }
}

/// The perspective view follows the hand like the equirect pan (dragging right turns the view
/// left), a scroll notch changes the field of view by a few percent, double-click resets.
#[test]
fn perspective_look_around_follows_the_hand_and_double_click_resets() {
    use envscope::model::display::{LookAround, Projection};
    if !gpu_available() {
        return;
    }
    // 60 Hz frames: the default quarter-second step is past egui's double-click window.
    let mut app = EnvscopeApp::new(Settings::default(), &AppOptions::default(), None);
    app.shared.stable_for_snapshots = true;
    let mut h = Harness::builder()
        .with_size(eframe::egui::Vec2::new(1100.0, 700.0))
        .with_step_dt(1.0 / 60.0)
        .wgpu()
        .build_ui_state(|ui, app: &mut EnvscopeApp| app.ui(ui), app);
    settle(&mut h);
    h.state_mut().push(Command::SetProjection(Projection::Perspective));
    settle(&mut h);
    h.get_by_label_contains("double-click to reset");
    // The view fills the central panel; (800, 380) lies inside it at 1100 x 700.
    let at = eframe::egui::pos2(800.0, 380.0);
    h.hover_at(at);
    h.step();
    h.drag_at(at);
    h.step();
    h.hover_at(at + eframe::egui::vec2(60.0, 0.0));
    h.step();
    h.drop_at(at + eframe::egui::vec2(60.0, 0.0));
    settle(&mut h);
    let la = h.state().panels.viewer.settings.look_around;
    // 60 points at 75 degrees over the view's height (under 700 points): 6.4 degrees or more,
    // to the left (yaw decreases, modulo 360).
    let turned = la.yaw_deg - 360.0;
    assert!((-15.0..-5.0).contains(&turned), "a 60-point drag right turned the yaw by {turned} degrees");
    assert_eq!(la.pitch_deg, 0.0);
    // Five wheel notches (50 points each) widen the view by about a fifth, not double it.
    h.hover_at(at);
    h.step();
    for _ in 0..5 {
        h.event(eframe::egui::Event::MouseWheel {
            unit: eframe::egui::MouseWheelUnit::Point,
            delta: eframe::egui::vec2(0.0, -50.0),
            phase: eframe::egui::TouchPhase::Move,
            source: eframe::egui::MouseWheelSource::Unknown,
            modifiers: Default::default(),
        });
        h.step();
    }
    // egui spreads a wheel notch over a few frames.
    for _ in 0..60 {
        h.step();
    }
    settle(&mut h);
    let fov = h.state().panels.viewer.settings.look_around.fov_deg;
    assert!(fov > 80.0 && fov < 110.0, "five notches took the field of view from 75 to {fov}");
    // Double-click resets yaw, pitch and field of view.
    for pressed in [true, false, true, false] {
        h.event(eframe::egui::Event::PointerButton {
            pos: at,
            button: eframe::egui::PointerButton::Primary,
            pressed,
            modifiers: Default::default(),
        });
        h.step();
    }
    settle(&mut h);
    assert_eq!(h.state().panels.viewer.settings.look_around, LookAround::default());
}

#[test]
fn a_broken_file_shows_a_toast_and_keeps_the_map() {
    if !gpu_available() {
        return;
    }
    let dir = support::temp_dir();
    let bad = dir.path().join("broken.exr");
    std::fs::write(&bad, b"v/1\x01 this is not an EXR file").unwrap();
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    let id = h.state().shared.map.as_ref().unwrap().id;
    h.state_mut().push(Command::Open(bad.clone()));
    settle(&mut h);
    let app = h.state();
    assert_eq!(app.shared.map.as_ref().unwrap().id, id, "the loaded map stays");
    let toast = app.shared.toasts.iter().find(|t| t.error).expect("an error toast");
    assert!(toast.detail.as_deref().unwrap_or("").contains("broken.exr"), "{toast:?}");
    // And the toast is on screen.
    h.get_by_label("could not open the file; the current map stays loaded");
}

#[test]
fn opens_a_file_given_on_the_command_line() {
    if !gpu_available() {
        return;
    }
    let dir = support::temp_dir();
    let path = dir.path().join("sky.exr");
    envscope::io::save(&path, &support::gradient(64, 32), &Default::default()).unwrap();
    let mut h = harness(AppOptions { file: Some(path.clone()), panel: Some(PanelId::Pdf), ..Default::default() });
    settle(&mut h);
    let app = h.state();
    assert_eq!(app.shared.map.as_ref().unwrap().image.width(), 64);
    assert_eq!(app.shared.recent.first(), Some(&path));
    assert!(app.panels.pdf.result.is_some());
}

#[test]
fn a_cube_texture_opens_as_the_map_in_every_panel() {
    use envscope::mapping::Layout;
    if !gpu_available() {
        return;
    }
    let dir = support::temp_dir();
    let path = dir.path().join("baked.ktx2");
    let faces: Vec<envscope::image::HdrImage> =
        (0..6).map(|f| envscope::image::HdrImage::filled(16, 16, [0.2 + 0.1 * f as f32, 0.5, 0.3])).collect();
    let levels = [envscope::io::ktx2::KtxLevel { faces: faces.iter().collect() }];
    std::fs::write(&path, envscope::io::ktx2::encode(&levels, envscope::io::ktx2::KtxFormat::Rgba16F, &[]).unwrap())
        .unwrap();
    let mut h = harness(AppOptions { file: Some(path.clone()), ..Default::default() });
    settle(&mut h);
    let map = h.state().shared.map.clone().expect("the cube opened");
    assert_eq!((map.image.width(), map.image.height(), map.layout), (96, 16, Layout::CubeStrip));
    assert_eq!(map.texture.as_ref().map(|t| (t.kind, t.levels)), Some(("cube", 1)));
    h.get_by_label("cube (level 0 as cube-strip)");
    for panel in [PanelId::Pdf, PanelId::Samples] {
        h.state_mut().push(Command::ShowPanel(panel));
        settle(&mut h);
        assert!(h.state().shared.toasts.iter().all(|t| !t.error), "{panel:?}: {:?}", h.state().shared.toasts);
    }
    assert!(h.state().panels.pdf.result.is_some());
}

#[test]
fn the_tone_map_table_matches_the_reference_curve() {
    use envscope::model::display::{to_rgba8, Look};
    use envscope::tonemap::ToneMap;
    let img = support::noise(256, 64, 9, 4.0);
    for tm in ToneMap::ALL {
        for ev in [-3.0f32, 0.0, 2.5] {
            let look = Look { ev, offset: 0.01, tonemap: tm, ..Default::default() };
            let fast = to_rgba8(&img, None, &look);
            let mut worst = 0i32;
            for (i, p) in img.pixels().iter().enumerate() {
                let c = envscope::tonemap::to_u8(tm.apply(*p, ev, 0.01));
                for k in 0..3 {
                    worst = worst.max((c[k] as i32 - fast[i * 4 + k] as i32).abs());
                }
            }
            assert!(worst <= 1, "{} at {ev} EV: table differs by {worst}/255", tm.name());
        }
    }
}

#[test]
fn the_preview_preserves_power_and_finds_special_texels() {
    use envscope::model::display::{display_map, Special};
    let mut img = support::gradient(512, 256);
    img.set(100, 40, [f32::NAN, 0.0, 0.0]);
    img.set(300, 200, [-1.0, 0.0, 0.0]);
    let p = display_map(&img, envscope::mapping::Layout::Equirect);
    assert_eq!((p.image.width(), p.image.height()), (512, 256));
    let mut big = support::gradient(4096, 2048);
    big.set(7, 3, [f32::INFINITY, 1.0, 1.0]);
    let pb = display_map(&big, envscope::mapping::Layout::Equirect);
    assert_eq!((pb.image.width(), pb.image.height()), (2048, 1024));
    let (full, reduced) = (
        envscope::stats::Statistics::of(&big.sanitized().0, envscope::mapping::Layout::Equirect).total_power,
        envscope::stats::Statistics::of(&pb.image, envscope::mapping::Layout::Equirect).total_power,
    );
    assert!((full - reduced).abs() < 1e-4 * full, "power {full} vs preview {reduced}");
    assert_eq!(p.special.iter().filter(|s| **s == Special::Nan).count(), 1);
    assert_eq!(p.special.iter().filter(|s| **s == Special::Negative).count(), 1);
    assert_eq!(pb.special.iter().filter(|s| **s == Special::Inf).count(), 1);
}

#[test]
fn a_broken_file_at_start_falls_back_to_the_default_map() {
    if !gpu_available() {
        return;
    }
    let dir = support::temp_dir();
    let bad = dir.path().join("broken.hdr");
    std::fs::write(&bad, b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 99999 +X 99999\n").unwrap();
    let mut h = harness(AppOptions { file: Some(bad), ..Default::default() });
    settle(&mut h);
    let app = h.state();
    assert!(app.shared.map.as_ref().is_some_and(|m| m.name.contains("embedded")), "the default map is shown");
    assert!(app.shared.toasts.iter().any(|t| t.error && t.detail.as_deref().unwrap_or("").contains("broken.hdr")));
}

fn small_bake() -> envscope::model::bake::BakeSettings {
    envscope::model::bake::BakeSettings {
        size: 16,
        samples: 16,
        lut_size: 16,
        lut_samples: 64,
        irradiance_size: 4,
        ..Default::default()
    }
}

/// The Mips panel's bake of [`small_bake`] on the device picker's `device`.
fn bake_on(
    opts: AppOptions,
    device: envscope::model::bake::BakeDeviceChoice,
) -> (Harness<'static, EnvscopeApp>, std::sync::Arc<envscope::model::bake::BakeResult>) {
    let mut h = harness(opts);
    settle(&mut h);
    h.state_mut().push(Command::SetBakeSettings(envscope::model::bake::BakeSettings { device, ..small_bake() }));
    h.state_mut().push(Command::ShowPanel(PanelId::Mips));
    h.state_mut().push(Command::Bake);
    settle(&mut h);
    let bake = h.state().panels.mips.result.clone().expect("the bake finishes");
    (h, bake)
}

#[test]
fn mips_bakes_on_the_gpu_and_falls_back_to_the_cpu_saying_why() {
    use envscope::model::bake::BakeDeviceChoice;
    if !gpu_available() {
        return;
    }
    // The device picker on gpu: the bake runs on the adapter and says so.
    let (h, bake) = bake_on(AppOptions::default(), BakeDeviceChoice::Gpu);
    assert!(bake.baked.device.starts_with("gpu: "), "{}", bake.baked.device);
    assert!(bake.fallback.is_none());
    h.get_by_label_contains("baked on gpu");
    assert!(bake.baked.mips.iter().all(Option::is_some));

    // With the GPU turned off the same choice bakes on the CPU and the panel says why.
    let (h, bake) = bake_on(AppOptions { no_gpu: true, ..Default::default() }, BakeDeviceChoice::Gpu);
    assert!(bake.baked.device.starts_with("cpu"), "{}", bake.baked.device);
    let why = bake.fallback.clone().expect("the fallback is stated");
    assert!(why.contains("--no-gpu"), "{why}");
    assert!(h.state().shared.toasts.iter().any(|t| t.text.contains("baked on the CPU")));
    assert!(h.query_all_by_label_contains("baked on the CPU").count() >= 2, "the toast and the panel say it");
}

#[test]
fn mips_bake_shows_every_level_with_errors_plan_and_export() {
    use envscope::model::bake::{MipLayout, MipProduct, PlanFor};
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    // Planned for the balls scene: roughness 0.224 and 0.548 on a 5-level chain sit between
    // mips 0-1 and 2-3, the visible sky needs mip 0, so mip 4 is skipped.
    h.state_mut().push(Command::SetBakeSettings(envscope::model::bake::BakeSettings {
        plan_for: PlanFor::CurrentScene,
        bc6h: true,
        ..small_bake()
    }));
    h.state_mut().push(Command::ShowPanel(PanelId::Mips));
    settle(&mut h);
    assert!(h.state().panels.mips.result.is_none(), "showing the tab does not start a bake");
    h.get_by_label_contains("no bake yet");
    h.state_mut().push(Command::Bake);
    settle(&mut h);
    let bake = h.state().panels.mips.result.clone().expect("the Mips panel bakes");
    assert_eq!(bake.baked.mips.len(), 5);
    assert!(bake.baked.mips[..4].iter().all(Option::is_some) && bake.baked.mips[4].is_none());
    assert!(bake.baked.plan.entries.iter().any(|e| e.product == envscope::bake::plan::Product::SpecularMip(4)
        && !e.needed
        && e.reason.contains("roughness")));
    assert!(
        bake.baked
            .reports
            .iter()
            .filter(|r| matches!(r.product, envscope::bake::plan::Product::SpecularMip(_)))
            .all(|r| r.error.is_some()),
        "each mip reports its error"
    );
    h.get_by_label("mip 4 (skipped)");
    h.get_by_label("skipped: specular mip 4");
    h.get_by_label("specular mip 3");
    h.snapshot("mips");
    // Each level and layout draws something different.
    let mip0 = h.render().unwrap();
    h.get_by_label("mip 3").click();
    settle(&mut h);
    assert_eq!(h.state().panels.mips.product, MipProduct::Specular(3));
    let mip3 = h.render().unwrap();
    let differing = mip0.pixels().zip(mip3.pixels()).filter(|(a, b)| a != b).count();
    assert!(differing > 1000, "mip 3 looks like mip 0 ({differing} pixels differ)");
    for l in MipLayout::ALL {
        h.get_by_label(l.name()).click();
        settle(&mut h);
        assert_eq!(h.state().panels.mips.layout, l);
    }
    h.get_by_label("irradiance").click();
    settle(&mut h);
    assert_eq!(h.state().panels.mips.product, MipProduct::Irradiance);
    assert!(h.query_by_label_contains("this level was skipped").is_none());
    // Export into a folder (the dialog is bypassed).
    let dir = support::temp_dir();
    h.state_mut().push(Command::ExportBake(Some(dir.path().to_path_buf())));
    settle(&mut h);
    let (_, out) = h.state().panels.mips.exported.clone().expect("exported");
    let files = out.files;
    for name in [
        "specular.ktx2",
        "irradiance.ktx2",
        "brdf_lut.ktx2",
        "sh9.json",
        "plan.json",
        "specular.dds",
        "specular_mip0.exr",
        "specular_bc6h.ktx2",
        "specular_bc6h.dds",
        "irradiance_bc6h.ktx2",
    ] {
        assert!(files.iter().any(|f| f.ends_with(name)) && dir.path().join(name).is_file(), "{name} written");
    }
    // The BC6H encodings' time and error are shown beside the export.
    h.get_by_label_contains("specular BC6H: encode");
    h.get_by_label_contains("irradiance BC6H: encode");
    // Planned for the scene, the chain skips mip 4, so the glTF light (whose levels map evenly
    // to roughness 0..1) is not written, and the panel says why.
    h.get_by_label_contains(
        "no glTF: the extension maps its levels evenly to roughness 0..1 and the plan skipped level(s) 4",
    );
    assert!(!dir.path().join("ibl.gltf").exists());
    let ktx =
        envscope::io::ktx2::decode(&std::fs::read(dir.path().join("specular.ktx2")).unwrap(), &Default::default())
            .unwrap();
    assert_eq!(ktx.levels.len(), 5);
    // Open a cube from "another baker" (envscope's own export, 2x brighter): both bakes are
    // graded at the same directions, its levels are shown beside envscope's, and its grade
    // reads the 2x.
    let levels: Vec<Vec<envscope::image::HdrImage>> = ktx
        .levels
        .iter()
        .map(|faces| {
            faces
                .iter()
                .map(|f| envscope::image::HdrImage::from_fn(f.width(), f.height(), |x, y| f.get(x, y).map(|v| 2.0 * v)))
                .collect()
        })
        .collect();
    let other = dir.path().join("other.ktx2");
    let kl: Vec<envscope::io::ktx2::KtxLevel> =
        levels.iter().map(|l| envscope::io::ktx2::KtxLevel { faces: l.iter().collect() }).collect();
    std::fs::write(&other, envscope::io::ktx2::encode(&kl, envscope::io::ktx2::KtxFormat::Rgba32F, &[]).unwrap())
        .unwrap();
    // (The export's lines push the level buttons below the fold of the side panel.)
    let layout = h.state().panels.mips.layout;
    h.state_mut().push(Command::ShowMip(MipProduct::Specular(1), layout));
    // Dropped on the Mips panel, a cube is another baker's bake to grade (not a new map).
    let map_id = h.state().shared.map_id();
    h.input_mut().dropped_files.push(std::sync::Arc::new(Dropped(other.clone())));
    settle(&mut h);
    assert_eq!(h.state().shared.map_id(), map_id, "the map stays");
    let opened = h.state().panels.mips.opened.clone().expect("the cube opened");
    assert_eq!(opened.grade.levels.len(), 5);
    assert_eq!(opened.own.len(), 4, "envscope's four baked levels are graded too");
    assert_eq!(opened.grade.roughness_from, "linear m/(levels-1)");
    for (own, theirs) in opened.own.iter().zip(&opened.grade.levels) {
        assert_eq!(own.level, theirs.level);
        // The same roughness mapping (m / 4) on both: reading 2x the values, the other's median
        // error is about 100%, give or take twice envscope's own.
        assert!((theirs.median_rel_error - 1.0).abs() <= 2.5 * own.median_rel_error + 0.02, "{own:?} vs {theirs:?}");
        assert!(theirs.worst_ratio > 1.5, "{theirs:?}");
    }
    h.get_by_label_contains("Grade: seamless bilinear reads");
    assert_eq!(h.state().panels.mips.shown_products(), vec![MipProduct::Specular(1), MipProduct::Opened(1)]);
    h.get_by_label("side by side with envscope's mip");
    h.state_mut().push(Command::ShowMip(MipProduct::Opened(4), layout));
    settle(&mut h);
    assert_eq!(h.state().panels.mips.product, MipProduct::Opened(4));
    // A broken cube is an error naming the file, and the opened one stays.
    let broken = dir.path().join("broken.ktx2");
    std::fs::write(&broken, b"not a texture at all").unwrap();
    h.state_mut().push(Command::OpenBake(Some(broken)));
    settle(&mut h);
    let app = h.state();
    assert!(
        app.shared.toasts.iter().any(|t| t.error && t.detail.as_deref().unwrap_or("").contains("broken.ktx2")),
        "{:?}",
        app.shared.toasts
    );
    assert!(app.panels.mips.opened.as_ref().is_some_and(|o| o.path == other));
    // Planned for everything, the whole chain is baked and exported as a glTF light too, its
    // encode and read-back error shown beside the export.
    h.state_mut().push(Command::SetBakeSettings(envscope::model::bake::BakeSettings {
        plan_for: PlanFor::Everything,
        ..small_bake()
    }));
    h.state_mut().push(Command::Bake);
    settle(&mut h);
    let everything = support::temp_dir();
    h.state_mut().push(Command::ExportBake(Some(everything.path().to_path_buf())));
    settle(&mut h);
    h.get_by_label_contains("glTF: 30 RGBD PNGs, 5 levels to 1 px");
    assert!(everything.path().join("ibl.gltf").is_file() && everything.path().join("ibl_specular_m4_nz.png").is_file());
}

#[test]
fn lut_panel_reads_out_scale_bias_and_multiple_scattering() {
    use envscope::brdf::ggx::Masking;
    use envscope::model::lut::{readout, LutSettings};
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    let settings =
        LutSettings { size: 32, samples: 256, slice_n_dot_v: 0.3, slice_roughness: 0.7, ..Default::default() };
    h.state_mut().push(Command::SetLutSettings(settings.clone()));
    h.state_mut().push(Command::ShowPanel(PanelId::Lut));
    settle(&mut h);
    let lut = h.state().panels.lut.result.as_ref().expect("LUT baked").lut.clone();
    assert_eq!((lut.size, lut.masking), (32, Masking::Separable));
    let o = readout(&lut, 0.3, 0.7);
    // The readout agrees with a fresh integral at that point (texel centres are 1/64 off, so
    // compare loosely) and its terms are consistent.
    let (s, b) = envscope::bake::brdf_lut::integrate(0.3, 0.7, Masking::Separable, 4096);
    assert!((o.scale - s).abs() < 0.03 && (o.bias - b).abs() < 0.03, "{o:?} vs ({s}, {b})");
    assert!((o.albedo - (o.scale + o.bias)).abs() < 1e-6 && (o.multiple_scattering - (1.0 - o.albedo)).abs() < 1e-6);
    assert!(o.multiple_scattering > 0.05, "rough GGX loses energy to single scattering: {o:?}");
    h.get_by_label(&format!("{:.5}", o.scale));
    h.get_by_label(&format!("{:.5}", o.multiple_scattering));
    h.snapshot("lut");
    // The readout follows the cursor: the table's centre is (0.5, 0.5); a click moves the slices.
    let table = h.get_by_label("BRDF LUT table").rect();
    h.hover_at(table.center());
    h.step();
    h.step();
    let (nv, r) = h.state().panels.lut.hover.expect("hovering the table");
    assert!((nv - 0.5).abs() < 0.02 && (r - 0.5).abs() < 0.02, "cursor at ({nv}, {r})");
    h.get_by_label("Readout under the cursor");
    h.get_by_label(&format!("{:.5}", readout(&lut, nv, r).scale));
    let target = table.center() + eframe::egui::vec2(table.width() * 0.25, -table.height() * 0.25);
    h.hover_at(target);
    h.step();
    h.drag_at(target);
    h.step();
    h.drop_at(target);
    settle(&mut h);
    let s = &h.state().panels.lut.settings;
    assert!(s.slice_n_dot_v > 0.6 && s.slice_roughness > 0.6, "slices at ({}, {})", s.slice_n_dot_v, s.slice_roughness);
    h.state_mut().push(Command::SetLutSettings(settings.clone()));
    settle(&mut h);
    // Height-correlated masking shadows less, so it keeps more energy.
    h.get_by_label("height-correlated").click();
    settle(&mut h);
    let hc = h.state().panels.lut.result.as_ref().unwrap().lut.clone();
    assert_eq!(hc.masking, Masking::HeightCorrelated);
    let o2 = readout(&hc, 0.3, 0.7);
    assert!(o2.albedo > o.albedo + 1e-3, "height-correlated E {} vs separable {}", o2.albedo, o.albedo);
    // Moving a slice does not bake again.
    let ptr = std::sync::Arc::as_ptr(&hc);
    h.state_mut().push(Command::SetLutSettings(LutSettings {
        masking: Masking::HeightCorrelated,
        slice_roughness: 0.2,
        ..settings
    }));
    settle(&mut h);
    assert_eq!(std::sync::Arc::as_ptr(&h.state().panels.lut.result.as_ref().unwrap().lut), ptr);
}

fn preview_status(
    h: &Harness<'static, EnvscopeApp>,
) -> std::sync::Arc<std::sync::Mutex<envscope::model::preview::PreviewStatus>> {
    h.state().panels.preview.worker.as_ref().expect("preview started").status.clone()
}

#[test]
fn preview_accumulates_beside_split_sum_and_tracks_error_against_time() {
    use envscope::app::panels::PreviewSettings;
    use envscope::model::preview::Device;
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    let settings = PreviewSettings { target_spp: 16, reference_spp: 64, sweep_seconds: 0.15, ..Default::default() };
    h.state_mut().push(Command::SetPreviewSettings(settings.clone()));
    h.state_mut().push(Command::ShowPanel(PanelId::Preview));
    settle(&mut h);
    let status = preview_status(&h);
    let first = {
        let s = status.lock().unwrap();
        assert_eq!(s.spp, 16);
        assert!(s.device.starts_with("wgpu"), "{}", s.device);
        assert!(s.notice.is_none() && s.error.is_none());
        let e = s.split_relmse.expect("split-sum compared");
        assert!(e.is_finite() && e > 0.0);
        s.images.clone().expect("images")
    };
    h.get_by_label("16 spp");
    h.snapshot("preview");
    // A material edit and an orbit each start a new accumulation of a different picture.
    let mut scene = h.state().shared.scene.edited.clone();
    if let envscope::scene::MaterialDesc::Conductor { alpha, roughness, .. } = &mut scene.spheres[2].material {
        *alpha = Some(0.9);
        *roughness = None;
    }
    h.state_mut().push(Command::SetPreviewScene(Box::new(scene)));
    settle(&mut h);
    let edited = status.lock().unwrap().images.clone().unwrap();
    assert_eq!(status.lock().unwrap().spp, 16);
    assert!(first.trace != edited.trace, "the material edit changed nothing");
    // Dragging the path-traced image orbits the camera (0.4 degrees per point).
    let yaw = h.state().shared.scene.orbit.yaw_deg;
    let image = h.get_by_label("path-traced preview").rect();
    h.drag_at(image.center());
    h.step();
    h.hover_at(image.center() + eframe::egui::vec2(50.0, 0.0));
    h.step();
    h.drop_at(image.center() + eframe::egui::vec2(50.0, 0.0));
    settle(&mut h);
    let turned = h.state().shared.scene.orbit.yaw_deg - yaw;
    assert!((turned - 20.0).abs() < 4.0, "a 50-point drag turned the orbit by {turned} degrees");
    assert!(status.lock().unwrap().images.clone().unwrap().trace != edited.trace, "the orbit changed nothing");
    // A reference, then relMSE against compute time for the running accumulation and for
    // every strategy in turn.
    h.state_mut().push(Command::RenderReference);
    settle(&mut h);
    {
        let s = status.lock().unwrap();
        assert_eq!(s.reference.as_ref().and_then(|r| r.spp), Some(64));
        let e = s.reference_relmse.expect("scored against the reference");
        assert!(e.is_finite() && e > 0.0 && e < 1.0, "{e}");
        assert!(!s.live.is_empty());
    }
    // A loaded reference must match the preview's size; one that does replaces the rendered one.
    let dir = support::temp_dir();
    let small = dir.path().join("small.exr");
    envscope::io::save(&small, &support::constant(64, 32, 1.0), &Default::default()).unwrap();
    h.state_mut().push(Command::LoadReference(Some(small)));
    settle(&mut h);
    assert!(status
        .lock()
        .unwrap()
        .error
        .as_deref()
        .unwrap_or("")
        .contains("the reference is 64x32 but the preview renders 256x192"));
    let grey = dir.path().join("grey.exr");
    envscope::io::save(&grey, &support::constant(256, 192, 0.5), &Default::default()).unwrap();
    h.state_mut().push(Command::LoadReference(Some(grey.clone())));
    settle(&mut h);
    {
        let s = status.lock().unwrap();
        assert_eq!(s.reference.as_ref().map(|r| r.source.clone()), Some(grey.display().to_string()));
        assert!(s.error.is_none());
    }
    h.state_mut().push(Command::RenderReference);
    settle(&mut h);
    h.state_mut().push(Command::RunAllStrategies);
    settle(&mut h);
    {
        let s = status.lock().unwrap();
        assert_eq!(s.curves.len(), envscope::trace::LightStrategy::ALL.len());
        for c in &s.curves {
            assert!(
                !c.points.is_empty() && c.points.iter().all(|p| p.0 > 0.0 && p.1.is_finite() && p.1 > 0.0),
                "{}: {:?}",
                c.label,
                c.points
            );
        }
    }
    // The CPU tracer on request.
    h.state_mut().push(Command::SetPreviewSettings(PreviewSettings { device: Device::Cpu, ..settings }));
    settle(&mut h);
    let s = status.lock().unwrap();
    assert!(s.device.starts_with("CPU"), "{}", s.device);
    assert_eq!(s.spp, 16);
}

#[test]
fn preview_without_a_gpu_runs_the_cpu_tracer_with_a_notice() {
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions { no_gpu: true, ..Default::default() });
    settle(&mut h);
    h.state_mut().push(Command::SetPreviewSettings(envscope::app::panels::PreviewSettings {
        target_spp: 4,
        ..Default::default()
    }));
    h.state_mut().push(Command::ShowPanel(PanelId::Preview));
    settle(&mut h);
    let status = preview_status(&h);
    let s = status.lock().unwrap();
    assert!(s.device.starts_with("CPU"), "{}", s.device);
    assert!(s.notice.as_deref().unwrap_or("").contains("CPU tracer runs instead"), "{:?}", s.notice);
    assert_eq!(s.spp, 4);
    drop(s);
    h.get_by_label_contains("CPU tracer runs instead");
}

#[test]
fn convergence_plots_each_strategy_and_exports_csv() {
    use envscope::model::converge::ConvergeSettings;
    use envscope::trace::render::LightStrategy;
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    use envscope::trace::SamplerKind;
    h.state_mut().push(Command::SetConvergeSettings(ConvergeSettings {
        strategies: vec![LightStrategy::Bsdf, LightStrategy::Mis],
        samplers: vec![SamplerKind::Independent, SamplerKind::Sobol],
        // Enough for 1, 2, ... spp to make two points even while the other app tests load
        // both cores (at 0.2 s a loaded run made one).
        budget_seconds: 1.0,
        reference_spp: 32,
        seed: 3,
    }));
    h.state_mut().push(Command::ShowPanel(PanelId::Convergence));
    h.state_mut().push(Command::RunConvergence);
    settle(&mut h);
    let c = h.state().panels.convergence.result.clone().expect("study finished");
    assert_eq!(c.report.strategies.len(), 4, "two strategies under two samplers");
    for s in [LightStrategy::Bsdf, LightStrategy::Mis] {
        for sampler in SamplerKind::ALL {
            let rows: Vec<_> = c.report.rows.iter().filter(|r| r.strategy == s && r.sampler == sampler).collect();
            assert!(rows.len() >= 2, "{s} {sampler}: {} points", rows.len());
            assert!(rows.iter().all(|r| r.relmse.is_finite() && r.relmse > 0.0 && r.seconds > 0.0));
        }
    }
    h.get_by_label("Efficiency at the budget: 1 / (relMSE x seconds)");
    assert!(h.query_all_by_label("mis").count() >= 1);
    assert!(h.query_all_by_label("mis+sobol").count() >= 1);
    let dir = support::temp_dir();
    let path = dir.path().join("convergence.csv");
    h.state_mut().push(Command::ExportCsv(Some(path.clone())));
    settle(&mut h);
    let csv = std::fs::read_to_string(&path).unwrap();
    assert!(csv.starts_with("strategy,sampler,spp,seconds,rmse,relmse,efficiency,at_budget\n"));
    assert!(csv.lines().any(|l| l.starts_with("mis,sobol,")), "{csv}");
    assert_eq!(csv.lines().count(), c.report.rows.len() + 1);
}

#[test]
fn preview_and_bake_stay_finite_on_stiff_maps() {
    use envscope::app::panels::PreviewSettings;
    use envscope::model::preview::Device;
    if !gpu_available() {
        return;
    }
    let dir = support::temp_dir();
    // A 7x3 map (not 2:1) with a one-texel sun 1e6 brighter than the sky, NaN, Inf and a
    // negative texel; and an all-black 4x2 map.
    let mut stiff = support::constant(7, 3, 0.5);
    stiff.set(3, 0, [5e5, 5e5, 5e5]);
    stiff.set(1, 1, [f32::NAN, 0.0, 0.0]);
    stiff.set(5, 2, [f32::INFINITY, 1.0, 1.0]);
    stiff.set(6, 1, [-0.01, 0.2, 0.2]);
    let stiff_path = dir.path().join("stiff.exr");
    envscope::io::save(&stiff_path, &stiff, &Default::default()).unwrap();
    let black_path = dir.path().join("black.exr");
    envscope::io::save(&black_path, &support::constant(4, 2, 0.0), &Default::default()).unwrap();
    for path in [stiff_path, black_path] {
        for device in [Device::Gpu, Device::Cpu] {
            let mut h = harness(AppOptions { file: Some(path.clone()), ..Default::default() });
            settle(&mut h);
            assert!(h.state().shared.toasts.iter().all(|t| !t.error), "{:?}", h.state().shared.toasts);
            h.state_mut().push(Command::SetPreviewSettings(PreviewSettings {
                target_spp: 4,
                device,
                ..Default::default()
            }));
            h.state_mut().push(Command::ShowPanel(PanelId::Preview));
            settle(&mut h);
            let status = preview_status(&h);
            let s = status.lock().unwrap();
            assert!(s.error.is_none(), "{}: {:?}", path.display(), s.error);
            assert_eq!(s.spp, 4);
            let e = s.split_relmse.expect("split-sum compared");
            assert!(e.is_finite(), "{}: split-sum relMSE {e}", path.display());
            assert!(s.samples_per_second.is_finite());
        }
        let mut h = harness(AppOptions { file: Some(path.clone()), ..Default::default() });
        settle(&mut h);
        h.state_mut().push(Command::SetBakeSettings(small_bake()));
        h.state_mut().push(Command::ShowPanel(PanelId::Mips));
        h.state_mut().push(Command::Bake);
        settle(&mut h);
        let bake = h.state().panels.mips.result.clone().expect("baked");
        for m in bake.baked.mips.iter().flatten() {
            assert!(
                m.strip.pixels().iter().all(|p| p.iter().all(|c| c.is_finite() && *c >= 0.0)),
                "{}: mip {} not finite",
                path.display(),
                m.level
            );
        }
        for r in &bake.baked.reports {
            // serde_json writes a non-finite number as null.
            assert!(
                r.error.as_ref().is_none_or(|e| e.is_finite()),
                "{}: {} error {:?}",
                path.display(),
                r.product,
                r.error
            );
        }
    }
}

#[test]
fn a_cancelled_pdf_build_stays_cancelled_until_asked_again() {
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    // Showing the panel queues its build for the next frame; Cancel queued behind it reaches
    // the job before it can finish (the build checks for it after making the sampler).
    h.state_mut().push(Command::ShowPanel(PanelId::Pdf));
    h.step();
    h.state_mut().push(Command::CancelJobs);
    settle(&mut h);
    let app = h.state();
    assert!(app.panels.pdf.result.is_none(), "the cancelled build left no pdf");
    assert!(app.shared.toasts.iter().all(|t| !t.error), "a cancel is not an error: {:?}", app.shared.toasts);
    assert_eq!(app.shared.toasts.iter().filter(|t| t.text == "pdf not built: cancelled").count(), 1);
    // Frames go by with the panel shown: nothing starts it again by itself.
    for _ in 0..30 {
        h.step();
        assert!(!h.state().panels.pdf.building() && !h.state().busy(), "the pdf build restarted by itself");
    }
    assert_eq!(h.state().shared.toasts.len(), 1, "notifications pile up: {:?}", h.state().shared.toasts);
    h.get_by_label("press Build to compute the pdf");
    h.get_by_label("Build").click();
    settle(&mut h);
    assert!(h.state().panels.pdf.result.is_some(), "Build makes the pdf");
}

#[test]
fn a_map_longer_than_a_texture_is_shown_reduced_and_says_so() {
    if !gpu_available() {
        return;
    }
    // 1 x 16384: the adapter's largest texture side is 8192 (lavapipe) or less.
    let dir = support::temp_dir();
    let path = dir.path().join("strip.exr");
    envscope::io::save(&path, &support::gradient(1, 16384), &Default::default()).unwrap();
    let mut h = harness(AppOptions { file: Some(path), ..Default::default() });
    settle(&mut h);
    let map = h.state().shared.map.clone().expect("the map loads");
    assert_eq!((map.image.width(), map.image.height()), (1, 16384));
    let (dw, dh) = (map.display.image.width(), map.display.image.height());
    assert!(dw <= 2048 && dh <= 2048, "display copy {dw}x{dh}");
    h.get_by_label_contains("shown at");
    for panel in [PanelId::Pdf, PanelId::Samples, PanelId::Viewer] {
        h.state_mut().push(Command::ShowPanel(panel));
        settle(&mut h);
    }
    h.render().unwrap();
}

#[test]
fn screenshot_mode_fails_when_its_files_do_not_load() {
    let dir = support::temp_dir();
    let bad = dir.path().join("broken.exr");
    std::fs::write(&bad, b"v/1\x01 not an EXR").unwrap();
    let shot = dir.path().join("shot.png");
    if !gpu_available() {
        return;
    }
    let outcome = |opts: AppOptions| {
        let mut h = harness(opts);
        let t0 = Instant::now();
        loop {
            h.step();
            if let Some(r) = h.state().screenshot_result.lock().unwrap().take() {
                break r;
            }
            assert!(t0.elapsed() < Duration::from_secs(30), "no screenshot result");
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    let e = outcome(AppOptions { file: Some(bad), screenshot: Some(shot.clone()), ..Default::default() })
        .expect_err("a screenshot of a file that did not load");
    assert!(e.to_string().contains("broken.exr"), "{e}");
    assert!(!shot.exists());
    // Samples to check that do not load: no shot of an empty panel either.
    let csv = dir.path().join("broken.csv");
    std::fs::write(&csv, "x,y,z\n0,1\n").unwrap();
    let e = outcome(AppOptions { samples: Some(csv), screenshot: Some(shot.clone()), ..Default::default() })
        .expect_err("a screenshot of samples that did not load");
    assert!(e.to_string().contains("broken.csv") && e.to_string().contains("line 2"), "{e}");
    assert!(!shot.exists());
}

/// A file dropped on the window, as the windowing layer hands it over.
#[derive(Debug)]
struct Dropped(std::path::PathBuf);

impl eframe::egui::DroppedFile for Dropped {
    fn path(&self) -> &std::path::Path {
        &self.0
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

#[test]
fn samples_from_a_dropped_csv_are_checked_with_their_bug_named() {
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    let map = h.state().shared.map.clone().unwrap();
    // Another renderer's samples with the handedness bug, written here: z negated (u -> 1 - u).
    let sampler = envscope::sampling::EnvSampler::build(
        &map.image,
        map.layout,
        envscope::sampling::Strategy::Env,
        Default::default(),
    );
    let drawn = envscope::sampling::draw(&sampler, 50_000, 21);
    let dir = support::temp_dir();
    let csv = dir.path().join("their_sampler.csv");
    let mut text = String::from("x,y,z,pdf\n");
    for s in &drawn {
        text += &format!("{},{},{},{}\n", s.direction.x, s.direction.y, -s.direction.z, s.pdf);
    }
    std::fs::write(&csv, text).unwrap();
    let drop = |h: &mut Harness<'static, EnvscopeApp>, path: &std::path::Path| {
        h.input_mut().dropped_files.push(std::sync::Arc::new(Dropped(path.to_path_buf())));
        settle(h);
    };
    drop(&mut h, &csv);
    assert_eq!(h.state().shown, PanelId::Samples, "a dropped CSV shows the Samples panel");
    let s = h.state().panels.samples.result.as_ref().expect("the dropped samples are checked");
    assert_eq!(s.file(), Some(csv.as_path()));
    assert_eq!(s.dirs.len(), 50_000, "the loaded directions replace the drawn ones");
    assert_eq!(s.check.as_ref().unwrap().best_match, "mirror-u");
    h.get_by_label("best match: mirror-u");
    let named = h.get_all_by_label_contains("their_sampler.csv: 50000 samples").count();
    assert_eq!(named, 2, "whose samples: named in the controls and over the images");
    h.get_by_label("chi-square FAIL against env");
    h.get_by_label("mirror-u");
    h.snapshot("samples_check");
    // A broken CSV: a visible error, and the checked samples stay.
    let broken = dir.path().join("broken.csv");
    std::fs::write(&broken, "x,y,z\n1,2\n").unwrap();
    drop(&mut h, &broken);
    let toast = h.state().shared.toasts.iter().find(|t| t.error).expect("an error toast");
    assert!(toast.detail.as_deref().unwrap_or("").contains("broken.csv"), "{toast:?}");
    assert_eq!(h.state().panels.samples.result.as_ref().unwrap().file(), Some(csv.as_path()));
    // A new map: the file's samples are checked again against it.
    let sky = dir.path().join("sky.exr");
    envscope::io::save(&sky, &support::gradient(128, 64), &Default::default()).unwrap();
    h.state_mut().push(Command::Open(sky));
    settle(&mut h);
    let s = h.state().panels.samples.result.as_ref().expect("checked again against the new map");
    assert_eq!((s.map_id, s.file()), (h.state().shared.map_id(), Some(csv.as_path())));
}

/// Every shortcut in the help overlay does what it says (tev's meanings where tev has the key).
#[test]
fn keyboard_shortcuts_do_what_the_help_overlay_lists() {
    use eframe::egui::{Key, Modifiers};
    use envscope::app::shortcuts::{EXPOSURE_STEP_EV, PAN_STEP_POINTS, SHORTCUTS, ZOOM_STEP};
    use envscope::model::display::Projection;
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    let press = |h: &mut Harness<'static, EnvscopeApp>, mods: Modifiers, key: Key| {
        h.key_press_modifiers(mods, key);
        h.step();
        h.step();
    };
    // Exposure.
    press(&mut h, Modifiers::NONE, Key::E);
    assert_eq!(h.state().shared.look.ev, EXPOSURE_STEP_EV);
    press(&mut h, Modifiers::SHIFT, Key::E);
    press(&mut h, Modifiers::SHIFT, Key::E);
    assert_eq!(h.state().shared.look.ev, -EXPOSURE_STEP_EV);
    // Zoom, pan and fit in the flat view.
    press(&mut h, Modifiers::NONE, Key::Plus);
    assert_eq!(h.state().panels.viewer.pan_zoom.zoom, ZOOM_STEP);
    h.get_by_label_contains("zoom 1.25x");
    press(&mut h, Modifiers::NONE, Key::ArrowLeft);
    press(&mut h, Modifiers::NONE, Key::ArrowUp);
    let pan = h.state().panels.viewer.pan_zoom.pan;
    assert_eq!(
        (pan.x, pan.y),
        (PAN_STEP_POINTS, PAN_STEP_POINTS),
        "Left and Up show what lies left of and above the view"
    );
    press(&mut h, Modifiers::NONE, Key::Minus);
    assert!((h.state().panels.viewer.pan_zoom.zoom - 1.0).abs() < 1e-6);
    press(&mut h, Modifiers::NONE, Key::F);
    assert_eq!(h.state().panels.viewer.pan_zoom, envscope::app::panels::PanZoom::default());
    // In the perspective view the arrows turn and +/- change the field of view.
    h.state_mut().push(Command::SetProjection(Projection::Perspective));
    settle(&mut h);
    press(&mut h, Modifiers::NONE, Key::ArrowRight);
    press(&mut h, Modifiers::NONE, Key::Plus);
    let la = h.state().panels.viewer.settings.look_around;
    assert_eq!(la.yaw_deg, 5.0, "Right turns the view right");
    assert!((la.fov_deg - 75.0 / ZOOM_STEP).abs() < 1e-4, "{}", la.fov_deg);
    press(&mut h, Modifiers::NONE, Key::F);
    assert_eq!(h.state().panels.viewer.settings.look_around, Default::default());
    // Tabs by number.
    press(&mut h, Modifiers::NONE, Key::Num2);
    assert_eq!(h.state().shown, PanelId::Pdf);
    press(&mut h, Modifiers::NONE, Key::Num1);
    assert_eq!(h.state().shown, PanelId::Viewer);
    // Export without a bake says so instead of doing nothing.
    press(&mut h, Modifiers::COMMAND, Key::E);
    assert!(h.state().shared.toasts.iter().any(|t| t.text.contains("nothing to export yet")));
    assert_eq!(h.state().shared.look.ev, -EXPOSURE_STEP_EV, "Ctrl+E is not E");
    // The help overlay lists every shortcut; Esc closes it, ? opens it too.
    press(&mut h, Modifiers::NONE, Key::H);
    assert!(h.state().help);
    h.get_by_label("Keyboard shortcuts");
    for s in SHORTCUTS {
        h.get_by_label(s.what);
    }
    press(&mut h, Modifiers::NONE, Key::Escape);
    assert!(!h.state().help);
    assert!(h.query_by_label("Keyboard shortcuts").is_none());
    press(&mut h, Modifiers::NONE, Key::Questionmark);
    assert!(h.state().help);
    press(&mut h, Modifiers::NONE, Key::Escape);
    // Presentation mode hides the side panel and the status bar; Esc brings them back.
    assert!(h.query_by_label("Statistics").is_some());
    press(&mut h, Modifiers::NONE, Key::F11);
    assert!(h.state().presentation);
    assert!(h.query_by_label("Statistics").is_none(), "no side panel in presentation mode");
    h.get_by_label_contains("presentation mode");
    press(&mut h, Modifiers::NONE, Key::Escape);
    assert!(!h.state().presentation);
    h.get_by_label("Statistics");
    // S switches the Preview's strategy (and only there).
    let before = h.state().panels.preview.settings.strategy;
    press(&mut h, Modifiers::NONE, Key::S);
    assert_eq!(h.state().panels.preview.settings.strategy, before, "S does nothing outside the Preview");
    press(&mut h, Modifiers::NONE, Key::Num6);
    press(&mut h, Modifiers::NONE, Key::S);
    assert_ne!(h.state().panels.preview.settings.strategy, before);
    press(&mut h, Modifiers::NONE, Key::Num1);
    settle(&mut h);
}

/// The probe reads the texel under the cursor and nothing once the cursor leaves the image or
/// the tab changes.
#[test]
fn the_probe_clears_when_the_cursor_leaves_the_image_or_the_tab_changes() {
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    // The equirect image fills the centre's width at 1100 x 700: (700, 350) is on it.
    h.hover_at(eframe::egui::pos2(700.0, 350.0));
    h.step();
    h.step();
    let p = h.state().shared.probe.clone().expect("the cursor is over the map");
    h.get_by_label_contains(&format!("({}, {})", p.texel.0, p.texel.1));
    h.get_by_label_contains("RGB ");
    // Over the side panel: nothing is probed, and the status bar says nothing stale once
    // the frames the app asks for are drawn (the status bar is drawn before the centre).
    h.hover_at(eframe::egui::pos2(100.0, 350.0));
    h.run();
    assert!(h.state().shared.probe.is_none());
    assert!(h.query_by_label_contains("RGB ").is_none());
    // Probing the PDF and switching to Mips leaves nothing behind.
    h.state_mut().push(Command::ShowPanel(PanelId::Pdf));
    settle(&mut h);
    h.hover_at(eframe::egui::pos2(600.0, 300.0));
    h.step();
    h.step();
    assert!(h.state().shared.probe.is_some(), "the PDF heatmap probes the map");
    h.state_mut().push(Command::ShowPanel(PanelId::Lut));
    h.run();
    assert!(h.state().shared.probe.is_none(), "the probe does not carry into another tab");
    assert!(h.query_by_label_contains("RGB ").is_none());
}

/// Where the desktop has no file dialog (no xdg portal), File > Open uses envscope's own: it
/// lists the folder's maps (not its other files), and choosing one opens it.
#[test]
fn without_a_desktop_dialog_the_in_app_dialog_opens_a_map() {
    use envscope::app::dialog::Purpose;
    if !gpu_available() {
        return;
    }
    let dir = support::temp_dir();
    let path = dir.path().join("sky.exr");
    envscope::io::save(&path, &support::gradient(64, 32), &Default::default()).unwrap();
    std::fs::write(dir.path().join("notes.txt"), "not a map").unwrap();
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    h.state_mut().shared.dialogs.desktop_missing = Some("the test runs without a portal".into());
    h.key_press_modifiers(eframe::egui::Modifiers::COMMAND, eframe::egui::Key::O);
    h.step();
    h.step();
    assert_eq!(h.state().shared.dialogs.in_app_purpose(), Some(Purpose::OpenMap));
    h.state_mut().shared.dialogs.set_in_app_folder(dir.path());
    h.step();
    h.step();
    h.get_by_label_contains("Open a map");
    assert!(h.query_by_label_contains("notes.txt").is_none(), "only maps are listed");
    h.get_by_label_contains("sky.exr").click();
    h.step();
    h.step();
    h.get_by_label("Open").click();
    settle(&mut h);
    assert!(h.state().shared.dialogs.in_app_purpose().is_none(), "the dialog closed");
    let app = h.state();
    assert_eq!(app.shared.map.as_ref().unwrap().image.width(), 64, "the chosen map is loaded");
    assert_eq!(app.shared.recent.first(), Some(&path));
    // Ctrl+Shift+O asks for B the same way; the chosen file is compared with the map.
    h.key_press_modifiers(eframe::egui::Modifiers::COMMAND | eframe::egui::Modifiers::SHIFT, eframe::egui::Key::O);
    h.step();
    h.step();
    assert_eq!(h.state().shared.dialogs.in_app_purpose(), Some(Purpose::OpenCompare));
    h.state_mut().shared.dialogs.set_in_app_folder(dir.path());
    h.step();
    h.step();
    // The dialog's entry (the status bar and the Viewer also name the loaded sky.exr).
    h.get_by_role_and_label(eframe::egui::accesskit::Role::Button, "🗋 sky.exr").click();
    h.step();
    h.step();
    h.get_by_label("Open").click();
    settle(&mut h);
    let c = h.state().panels.viewer.compared.clone().expect("B is compared");
    assert_eq!(c.name, "sky.exr");
    assert_eq!(c.error.max_abs_error, 0.0, "the map against itself");
}

/// One bake serves every panel: the BRDF LUT tab shows the Mips bake's LUT when its parameters
/// match (no second LUT job), and the Preview traces with the bake's split-sum products.
#[test]
fn the_mips_bake_is_shared_with_the_lut_tab_and_the_preview() {
    use envscope::model::lut::LutSettings;
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    let bake = envscope::model::bake::BakeSettings { size: 32, ..small_bake() };
    h.state_mut().push(Command::SetBakeSettings(bake.clone()));
    h.state_mut().push(Command::ShowPanel(PanelId::Mips));
    h.state_mut().push(Command::Bake);
    settle(&mut h);
    let baked = h.state().panels.mips.result.clone().expect("baked");
    // The LUT tab at the bake's LUT parameters: the bake's LUT, no job.
    h.state_mut().push(Command::SetLutSettings(LutSettings {
        size: bake.lut_size,
        samples: bake.lut_samples,
        masking: bake.masking,
        ..Default::default()
    }));
    h.state_mut().push(Command::ShowPanel(PanelId::Lut));
    h.step();
    h.step();
    assert!(h.state().shared.jobs.running().is_empty(), "no LUT is baked again");
    let lut = h.state().panels.lut.result.as_ref().expect("the bake's LUT is shown").lut.clone();
    assert_eq!(lut.image.pixels(), baked.baked.lut.as_ref().unwrap().image.pixels());
    h.get_by_label_contains("made by the Mips bake");
    // Other parameters: baked by the LUT tab itself.
    h.state_mut().push(Command::SetLutSettings(LutSettings { size: 16, samples: 32, ..Default::default() }));
    settle(&mut h);
    h.get_by_label_contains("made by this panel");
    // The Preview uses the bake's split-sum products and says so.
    h.state_mut().push(Command::SetPreviewSettings(envscope::app::panels::PreviewSettings {
        target_spp: 4,
        ..Default::default()
    }));
    h.state_mut().push(Command::ShowPanel(PanelId::Preview));
    settle(&mut h);
    let status = preview_status(&h);
    let note = status.lock().unwrap().split_note.clone();
    assert!(note.contains("the Mips bake's (32-texel faces"), "{note}");
    assert!(status.lock().unwrap().split_relmse.is_some_and(f64::is_finite));
}

/// At 800 x 500 no two pieces of text or controls overlap on any tab (their rects, where they
/// show in the window, are disjoint), and the probe has its row.
#[test]
fn at_800_by_500_no_widgets_overlap_on_any_tab() {
    use egui_kittest::kittest::NodeT;
    if !gpu_available() {
        return;
    }
    // With a B loaded, so the Viewer's compare section and its figures are laid out too.
    let dir = support::temp_dir();
    let b_path = dir.path().join("b.exr");
    envscope::io::save(&b_path, &support::gradient(128, 64), &Default::default()).unwrap();
    let opts = AppOptions { compare: Some(b_path), ..Default::default() };
    let mut app = EnvscopeApp::new(Settings::default(), &opts, None);
    app.shared.stable_for_snapshots = true;
    let mut h = Harness::builder()
        .with_size(eframe::egui::Vec2::new(800.0, 500.0))
        .wgpu()
        .build_ui_state(|ui, app: &mut EnvscopeApp| app.ui(ui), app);
    settle(&mut h);
    h.state_mut().push(Command::SetBakeSettings(small_bake()));
    h.state_mut().push(Command::SetPreviewSettings(envscope::app::panels::PreviewSettings {
        target_spp: 2,
        ..Default::default()
    }));
    let window = eframe::egui::Rect::from_min_size(eframe::egui::Pos2::ZERO, eframe::egui::vec2(800.0, 500.0));
    for panel in PanelId::ALL {
        h.state_mut().push(Command::ShowPanel(panel));
        if panel == PanelId::Mips {
            h.state_mut().push(Command::Bake);
        }
        settle(&mut h);
        // Leaves with text (labels, buttons, values), with the pane (panel) they are drawn in:
        // a pane clips what overflows it, so only widgets of one pane can cover each other.
        let leaves: Vec<(String, String, eframe::egui::Rect)> = h
            .query_all_by(|n| {
                // (A panel's resize handle is an invisible strip along its edge.)
                n.children().next().is_none()
                    && n.label().or_else(|| n.value()).is_some_and(|t| !t.trim().is_empty() && t != "Resize panel")
            })
            .map(|n| {
                let text = n.accesskit_node().label().or_else(|| n.accesskit_node().value()).unwrap_or_default();
                let mut pane = String::new();
                let mut up = n.parent();
                while let Some(p) = up {
                    if p.accesskit_node().role() == eframe::egui::accesskit::Role::Pane {
                        pane = format!("{:?}", p.accesskit_node().id());
                        break;
                    }
                    up = p.parent();
                }
                (pane, text, n.rect().intersect(window))
            })
            .filter(|(_, _, r)| r.is_positive())
            .collect();
        let mut overlaps = Vec::new();
        for (i, (pa, ta, a)) in leaves.iter().enumerate() {
            for (pb, tb, b) in &leaves[i + 1..] {
                let o = a.intersect(*b);
                if pa == pb && o.is_positive() && o.area() > 4.0 && !a.contains_rect(*b) && !b.contains_rect(*a) {
                    overlaps.push(format!("{ta:?} {a:?} / {tb:?} {b:?}"));
                }
            }
        }
        assert!(overlaps.is_empty(), "{panel:?} at 800x500: {} overlaps:\n{}", overlaps.len(), overlaps.join("\n"));
    }
}

/// A/B compare in the Viewer: B (the map at twice its radiance, same size) loads beside A with
/// full-resolution metrics equal to relMSE computed here; A | B shows A left of the line and
/// B right of it; |B - A| (= A) draws exactly as A; the probe reads both; C cycles the views;
/// FLIP is computed on request; a broken B keeps the current one; the bake's mip 0 compares
/// by direction.
#[test]
fn a_b_compare_splits_shows_differences_and_probes_both() {
    use eframe::egui::{Key, Modifiers};
    use envscope::model::compare::CompareView;
    if !gpu_available() {
        return;
    }
    let dir = support::temp_dir();
    let a = envscope::io::load_default().image;
    let doubled = envscope::image::HdrImage::from_fn(a.width(), a.height(), |x, y| a.get(x, y).map(|v| 2.0 * v));
    let b_path = dir.path().join("doubled.exr");
    let float =
        envscope::io::SaveOptions { exr_precision: envscope::io::exr::ExrPrecision::Float, ..Default::default() };
    envscope::io::save(&b_path, &doubled, &float).unwrap();
    let mut h = harness(AppOptions { compare: Some(b_path.clone()), ..Default::default() });
    settle(&mut h);
    assert_eq!(h.state().shown, PanelId::Viewer);
    let c = h.state().panels.viewer.compared.clone().expect("B is compared");
    assert!(c.full_resolution, "same size and layout: {}", c.grid_note);
    // relMSE of B = 2A against A: mean over finite texels and channels of A^2 / (A^2 + 0.01).
    let (mut sum, mut n) = (0.0f64, 0u64);
    for p in a.pixels().iter().filter(|p| p.iter().all(|v| v.is_finite())) {
        for v in p {
            let v = *v as f64;
            sum += v * v / (v * v + 1e-2);
            n += 1;
        }
    }
    let want = sum / n as f64;
    assert!((c.error.relmse - want).abs() <= 1e-9 * want.max(1.0), "relMSE {} vs {want}", c.error.relmse);
    assert_eq!(h.state().panels.viewer.settings.compare_view, CompareView::Split);
    h.get_by_label_contains("B: doubled.exr");
    // Renders of A alone, B alone and the split (the line at the middle of the view).
    let render = |h: &mut Harness<'static, EnvscopeApp>, v: CompareView| {
        h.state_mut().push(Command::SetCompareView(v));
        settle(h);
        h.render().unwrap()
    };
    let only_a = render(&mut h, CompareView::A);
    let only_b = render(&mut h, CompareView::B);
    let split = render(&mut h, CompareView::Split);
    let difference = render(&mut h, CompareView::Difference);
    let px = |img: &image::RgbaImage, x: u32, y: u32| img.get_pixel(x, y).0;
    // The central view spans about x 290..1100 at 1100 x 700: 450 is left of the line, 1000
    // right of it; y 420 is on the map (ground, not saturated at twice its radiance).
    let (left, right, y) = (450, 1000, 420);
    assert_ne!(px(&only_a, right, y), px(&only_b, right, y), "B is brighter than A");
    assert_eq!(px(&split, left, y), px(&only_a, left, y), "A left of the line");
    assert_eq!(px(&split, right, y), px(&only_b, right, y), "B right of the line");
    for x in [left, 700, right] {
        assert_eq!(px(&difference, x, y), px(&only_a, x, y), "|B - A| = A draws as A at x {x}");
    }
    // The probe reads both, at full resolution.
    h.hover_at(eframe::egui::pos2(left as f32, y as f32));
    h.step();
    h.step();
    let p = h.state().shared.probe.clone().expect("the cursor is over the map");
    assert_eq!(p.b_rgb, Some(p.rgb.map(|v| 2.0 * v)));
    h.get_by_label_contains("ΔY ");
    // C cycles the views (from the split: difference, relative, FLIP).
    h.state_mut().push(Command::SetCompareView(CompareView::Split));
    settle(&mut h);
    h.key_press_modifiers(Modifiers::NONE, Key::C);
    settle(&mut h);
    assert_eq!(h.state().panels.viewer.settings.compare_view, CompareView::Difference);
    h.key_press_modifiers(Modifiers::NONE, Key::C);
    h.key_press_modifiers(Modifiers::NONE, Key::C);
    settle(&mut h);
    assert_eq!(h.state().panels.viewer.settings.compare_view, CompareView::Flip);
    let flip = h.state().panels.viewer.flip.clone().expect("FLIP is computed when its view shows");
    assert!(flip.result.mean > 0.0 && flip.result.mean < 1.0, "FLIP mean {}", flip.result.mean);
    h.get_by_label_contains("FLIP mean");
    // A B that does not load: an error toast, the current B stays.
    let broken = dir.path().join("broken.exr");
    std::fs::write(&broken, b"not an exr").unwrap();
    h.state_mut().push(Command::OpenCompare(Some(broken)));
    settle(&mut h);
    assert!(h.state().shared.toasts.iter().any(|t| t.error), "a broken B is reported");
    assert_eq!(h.state().panels.viewer.compared.as_ref().map(|c| c.id), Some(c.id));
    // The bake's mip 0 (a cube strip) against the map: by direction, on A's grid.
    h.state_mut().push(Command::SetBakeSettings(envscope::model::bake::BakeSettings { size: 32, ..small_bake() }));
    h.state_mut().push(Command::ShowPanel(PanelId::Mips));
    h.state_mut().push(Command::Bake);
    settle(&mut h);
    h.state_mut().push(Command::ShowPanel(PanelId::Viewer));
    h.state_mut().push(Command::CompareBakeMip0);
    settle(&mut h);
    let m = h.state().panels.viewer.compared.clone().unwrap();
    assert!(m.name.contains("mip 0 (32 px faces)"), "{}", m.name);
    assert!(!m.full_resolution && m.grid_note.contains("resampled"), "{}", m.grid_note);
    // Mip 0 is the map resampled to 32-texel faces: close to it on average, not equal.
    assert!(m.error.relmse > 0.0 && m.error.relmse < 0.5, "relMSE {}", m.error.relmse);
    // Closing B leaves A alone.
    h.state_mut().push(Command::ClearCompare);
    settle(&mut h);
    assert!(h.state().panels.viewer.compared.is_none());
    assert!(h.query_by_label_contains("B: ").is_none());
}

/// A sky with one 6-degree sun at elevation 30, azimuth 0 (+X: the middle of the equirect
/// view), written as `dir/sun.exr`.
fn write_sun_sky(dir: &std::path::Path) -> std::path::PathBuf {
    let sun_dir = glam::DVec3::new(30f64.to_radians().cos(), 30f64.to_radians().sin(), 0.0);
    let img = envscope::image::HdrImage::from_fn(256, 128, |x, y| {
        let d = envscope::mapping::equirect::uv_to_dir_f64((x as f64 + 0.5) / 256.0, (y as f64 + 0.5) / 128.0);
        let sky = if d.y > 0.0 { 0.5 + 0.5 * d.y as f32 } else { 0.2 };
        // Limb-darkened (a peaked profile, not a clipped plateau).
        let rho = d.dot(sun_dir).clamp(-1.0, 1.0).acos() / 3f64.to_radians();
        let sun = if rho < 1.0 { 5e3 * (1.0 - 0.6 * (1.0 - (1.0 - rho * rho).sqrt())) as f32 } else { 0.0 };
        [sky + sun, sky + sun, sky + 0.8 * sun]
    });
    let path = dir.join("sun.exr");
    let float =
        envscope::io::SaveOptions { exr_precision: envscope::io::exr::ExrPrecision::Float, ..Default::default() };
    envscope::io::save(&path, &img, &float).unwrap();
    path
}

#[test]
fn a_map_opened_on_another_panel_has_its_lights_found_once_the_viewer_is_shown() {
    if !gpu_available() {
        return;
    }
    let dir = support::temp_dir();
    let path = write_sun_sky(dir.path());
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    h.state_mut().push(Command::ShowPanel(PanelId::Lut));
    h.state_mut().push(Command::Open(path));
    settle(&mut h);
    let map = h.state().shared.map.clone().unwrap();
    assert!(map.name.contains("sun.exr"));
    // Settling waits for every job: a search started on load would have finished by now.
    assert!(h.state().panels.viewer.lights_of(&map).is_none(), "the lights were searched for on another panel");
    h.state_mut().push(Command::ShowPanel(PanelId::Viewer));
    settle(&mut h);
    let det = h.state().panels.viewer.lights_of(&map).expect("showing the Viewer finds the lights");
    assert_eq!(det.report.lights.len(), 1);
    // Extracting on a map whose lights were not searched for starts the search (and says so).
    h.state_mut().push(Command::ShowPanel(PanelId::Lut));
    h.state_mut().push(Command::OpenDefault);
    settle(&mut h);
    let default_map = h.state().shared.map.clone().unwrap();
    assert!(h.state().panels.viewer.lights_of(&default_map).is_none());
    h.state_mut().push(Command::ExtractLights);
    settle(&mut h);
    assert!(h.state().panels.viewer.lights_of(&default_map).is_some(), "asking to extract found the lights");
}

#[test]
fn the_viewer_marks_the_lights_extracts_them_and_exports_the_files() {
    if !gpu_available() {
        return;
    }
    let dir = support::temp_dir();
    let path = write_sun_sky(dir.path());
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    h.state_mut().push(Command::Open(path.clone()));
    settle(&mut h);
    let map = h.state().shared.map.clone().unwrap();
    assert!(map.name.contains("sun.exr"));
    let det = h.state().panels.viewer.lights_of(&map).expect("the lights were found when the map loaded");
    assert_eq!(det.report.lights.len(), 1);
    let light = det.report.lights[0].clone();
    assert!((light.elevation_deg - 30.0).abs() < 0.5 && light.azimuth_deg.abs() < 0.5, "{light:?}");
    assert!(!light.clipped);
    // The statistics list it, and the view marks it: the mark's ink is drawn with the marks
    // on and not with them off.
    h.get_by_label_contains("light 1 · el ");
    let ink = |img: &image::RgbaImage| {
        img.pixels().filter(|p| p.0[0] > 240 && (200..=220).contains(&p.0[1]) && p.0[2] < 80).count()
    };
    let marked = h.render().unwrap();
    h.state_mut().push(Command::SetMarkLights(false));
    settle(&mut h);
    let unmarked = h.render().unwrap();
    assert!(ink(&marked) > ink(&unmarked) + 50, "marks drawn: {} vs {}", ink(&marked), ink(&unmarked));
    h.state_mut().push(Command::SetMarkLights(true));
    settle(&mut h);
    // Every projection draws the mark (the perspective view looks along -Z by default, so
    // it is turned toward the light first).
    for p in [
        envscope::model::display::Projection::CubeCross,
        envscope::model::display::Projection::Octahedral,
        envscope::model::display::Projection::Equirect,
    ] {
        h.state_mut().push(Command::SetProjection(p));
        settle(&mut h);
        assert!(ink(&h.render().unwrap()) > ink(&unmarked) + 20, "{p:?} marks the light");
    }
    // Extract: the residual is shown as B, without the sun.
    // (The button is below the fold of the side panel at this size: the command it pushes.)
    h.get_by_label("Extract lights");
    h.state_mut().push(Command::ExtractLights);
    settle(&mut h);
    let c = h.state().panels.viewer.compared.clone().expect("the residual is B");
    assert_eq!(c.source, envscope::model::compare::CompareSource::Residual);
    let residual_power = envscope::stats::Statistics::of(&c.image, c.layout).total_power;
    assert!((residual_power + light.power) / map.stats.total_power - 1.0 < 0.005);
    // Export into a folder: the three files, the residual's power + the light's = the map's.
    let out = dir.path().join("lights out");
    h.state_mut().push(Command::ExportLights(Some(out.clone())));
    settle(&mut h);
    for f in envscope::lights::EXTRACT_FILES {
        assert!(out.join(f).is_file(), "{f} written");
    }
    let written = envscope::io::load(out.join("residual.exr"), &Default::default()).unwrap().image;
    let p = envscope::stats::Statistics::of(&written, envscope::mapping::Layout::Equirect).total_power;
    assert!(((p + light.power) / map.stats.total_power - 1.0).abs() < 0.005);
    h.get_by_label_contains("exported 3 files");
    // A new map drops the residual of the old one.
    h.state_mut().push(Command::OpenDefault);
    settle(&mut h);
    assert!(h.state().panels.viewer.compared.is_none());
}

#[test]
fn the_preview_renders_with_the_extracted_lights() {
    use envscope::app::panels::PreviewSettings;
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    let plain = PreviewSettings { target_spp: 16, ..Default::default() };
    h.state_mut().push(Command::SetPreviewSettings(plain.clone()));
    h.state_mut().push(Command::ShowPanel(PanelId::Preview));
    settle(&mut h);
    let (plain_relmse, plain_images) = {
        let s = preview_status(&h);
        let s = s.lock().unwrap();
        (s.split_relmse.unwrap(), s.images.clone().unwrap())
    };
    h.state_mut().push(Command::SetPreviewSettings(PreviewSettings { extracted_lights: true, ..plain }));
    settle(&mut h);
    let e = h.state().panels.preview.extraction.clone().expect("the lights were extracted");
    assert_eq!(e.2.len(), 1, "the embedded map has one sun");
    h.get_by_label_contains("sun light(s) (");
    let s = preview_status(&h);
    let s = s.lock().unwrap();
    assert!(s.error.is_none(), "{:?}", s.error);
    assert_eq!(s.spp, 16);
    assert!(s.notes.iter().any(|n| n.component == "sun lights" && n.used), "plan: {:?}", s.notes);
    assert!(s.split_note.contains("sun light(s) added as exact disks"), "{}", s.split_note);
    // The split-sum carries the sun too: its error against the path tracer stays of the same
    // size as with the map as it is, and the picture changes only by noise.
    let relmse = s.split_relmse.unwrap();
    assert!(relmse.is_finite() && relmse < 2.0 * plain_relmse + 0.01, "{relmse} vs {plain_relmse}");
    assert_ne!(s.images.as_ref().unwrap().trace, plain_images.trace);
}
