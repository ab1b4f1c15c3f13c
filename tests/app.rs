//! The real app driven through egui_kittest: panels open, exposure and tone map change what is
//! drawn, samples are drawn and checked, a broken file leaves the loaded map in place, and
//! each panel's rendering (wgpu, lavapipe in CI) matches its snapshot (`UPDATE_SNAPSHOTS=1`
//! refreshes them).
#![cfg(feature = "gui")]

mod support;

use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use envscope::app::{AppOptions, Command, EnvscopeApp, Panel, Settings};
use std::time::{Duration, Instant};

fn harness(opts: AppOptions) -> Harness<'static, EnvscopeApp> {
    let mut app = EnvscopeApp::new(Settings::default(), &opts, None);
    app.stable_for_snapshots = true;
    Harness::builder().with_size(eframe::egui::Vec2::new(1100.0, 700.0)).wgpu().build_ui_state(|ui, app: &mut EnvscopeApp| app.ui(ui), app)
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
    img.pixels().map(|p| (p.0[0] as f64 + p.0[1] as f64 + p.0[2] as f64) / 3.0).sum::<f64>() / (img.width() * img.height()) as f64
}

#[test]
fn panels_open_and_show_their_content() {
    if !gpu_available() {
        return;
    }
    let mut h = harness(AppOptions::default());
    settle(&mut h);
    assert!(h.state().map.as_ref().is_some_and(|m| m.name.contains("embedded")));
    h.get_by_label("PDF").click();
    settle(&mut h);
    assert_eq!(h.state().settings.panel, Panel::Pdf);
    let pdf = h.state().pdf.as_ref().expect("the pdf panel builds the pdf");
    assert!(!pdf.top.is_empty() && pdf.top[0].2 > 0.0);
    h.snapshot("pdf");
    h.get_by_label("Samples").click();
    settle(&mut h);
    assert_eq!(h.state().settings.panel, Panel::Samples);
    h.get_by_label("Draw 16384 samples").click();
    settle(&mut h);
    let s = h.state().samples.as_ref().expect("samples drawn");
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
    let mut look = h.state().settings.look;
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
    for p in envscope::app::view::Projection::ALL {
        h.state_mut().push(Command::SetProjection(p));
        settle(&mut h);
        assert_eq!(h.state().settings.projection, p);
    }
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
    let id = h.state().map.as_ref().unwrap().id;
    h.state_mut().push(Command::Open(bad.clone()));
    settle(&mut h);
    let app = h.state();
    assert_eq!(app.map.as_ref().unwrap().id, id, "the loaded map stays");
    let toast = app.toasts.iter().find(|t| t.error).expect("an error toast");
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
    let mut h = harness(AppOptions { file: Some(path.clone()), panel: Some(Panel::Pdf), ..Default::default() });
    settle(&mut h);
    let app = h.state();
    assert_eq!(app.map.as_ref().unwrap().image.width(), 64);
    assert_eq!(app.settings.recent.first(), Some(&path));
    assert!(app.pdf.is_some());
}

#[test]
fn the_tone_map_table_matches_the_reference_curve() {
    use envscope::app::view::{to_rgba8, Look};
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
    use envscope::app::view::{preview, Special};
    let mut img = support::gradient(512, 256);
    img.set(100, 40, [f32::NAN, 0.0, 0.0]);
    img.set(300, 200, [-1.0, 0.0, 0.0]);
    let p = preview(&img, envscope::mapping::Layout::Equirect);
    assert_eq!((p.image.width(), p.image.height()), (512, 256));
    let mut big = support::gradient(4096, 2048);
    big.set(7, 3, [f32::INFINITY, 1.0, 1.0]);
    let pb = preview(&big, envscope::mapping::Layout::Equirect);
    assert_eq!((pb.image.width(), pb.image.height()), (2048, 1024));
    let (full, reduced) = (big.sanitized().0.statistics(envscope::mapping::Layout::Equirect).total_power, pb.image.statistics(envscope::mapping::Layout::Equirect).total_power);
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
    assert!(app.map.as_ref().is_some_and(|m| m.name.contains("embedded")), "the default map is shown");
    assert!(app.toasts.iter().any(|t| t.error && t.detail.as_deref().unwrap_or("").contains("broken.hdr")));
}
