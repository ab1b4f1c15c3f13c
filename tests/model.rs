//! The app's model without a UI (`envscope::model`), as the core builds it: loading a map, a
//! strategy's pdf, drawn samples, a bake, the convergence study and the preview worker on the
//! CPU tracer. Runs under `--no-default-features` too.

mod support;

use envscope::io::Limits;
use envscope::mapping::Layout;
use envscope::model::jobs::{JobError, JobProgress};
use envscope::model::map::load_map;
use envscope::model::pdf::build_pdf;
use envscope::model::preview::{Device, Preview, PreviewRequest, ScenePick};
use envscope::model::samples::{draw_samples, draw_samples_first, estimate_powers, SampleSettings};
use envscope::progress::Progress;
use envscope::sampling::Strategy;
use envscope::stats::Statistics;
use std::time::{Duration, Instant};

fn saved(img: &envscope::HdrImage, name: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = support::temp_dir();
    let path = dir.path().join(name);
    envscope::io::save(&path, img, &Default::default()).unwrap();
    (dir, path)
}

#[test]
fn a_loaded_map_carries_its_statistics_and_a_power_preserving_display_copy() {
    let img = support::gradient(256, 128);
    let (_dir, path) = saved(&img, "sky.exr");
    let map = load_map(Some(&path), 7, &Limits::default(), &JobProgress::default()).unwrap();
    assert_eq!((map.id, map.layout, map.image.width()), (7, Layout::Equirect, 256));
    assert_eq!(map.stats, Statistics::of(&map.image, Layout::Equirect));
    let shown = Statistics::of(&map.display.image, Layout::Equirect).total_power;
    assert!(support::rel_err(shown, map.stats.total_power) < 1e-4, "{shown} vs {}", map.stats.total_power);
    assert_eq!(map.histogram.counts.iter().sum::<u64>(), 256 * 128);
    let default = load_map(None, 1, &Limits::default(), &JobProgress::default()).unwrap();
    assert!(default.name.contains("embedded") && default.path.is_none());
}

#[test]
fn a_bad_file_fails_naming_it_and_a_cancel_is_not_a_failure() {
    let dir = support::temp_dir();
    let bad = dir.path().join("bad.hdr");
    std::fs::write(&bad, b"not a radiance file").unwrap();
    match load_map(Some(&bad), 1, &Limits::default(), &JobProgress::default()) {
        Err(JobError::Failed(why)) => assert!(why.contains("bad.hdr"), "{why}"),
        other => panic!("expected a failure, got {:?}", other.err()),
    }
    let (_dir, path) = saved(&support::constant(8, 4, 1.0), "ok.exr");
    let cancelled = JobProgress::default();
    cancelled.cancel();
    assert!(cancelled.cancelled());
    assert_eq!(load_map(Some(&path), 1, &Limits::default(), &cancelled).err(), Some(JobError::Cancelled));
}

#[test]
fn the_pdf_grid_is_uniform_on_a_constant_map_and_the_top_texels_hold_the_sun() {
    let (_d, path) = saved(&support::constant(64, 32, 0.5), "flat.exr");
    let map = load_map(Some(&path), 1, &Limits::default(), &JobProgress::default()).unwrap();
    let pdf = build_pdf(&map, Strategy::Env, &JobProgress::default()).unwrap();
    let uniform = (1.0 / (4.0 * std::f32::consts::PI)).log10();
    assert!(pdf.log_pdf.pixels().iter().all(|p| (p[0] - uniform).abs() < 1e-5), "a constant map samples uniformly");
    // One texel 1e4 brighter than the sky: it tops the list with most of the probability, the
    // list is sorted and no texel has more probability than there is.
    let (_d2, sun) = saved(&support::hot_texel(64, 32, 40, 12, 0.01, 100.0), "sun.exr");
    let map = load_map(Some(&sun), 2, &Limits::default(), &JobProgress::default()).unwrap();
    let pdf = build_pdf(&map, Strategy::Env, &JobProgress::default()).unwrap();
    assert_eq!((pdf.top[0].0, pdf.top[0].1), (40, 12));
    assert!(pdf.top[0].2 > 0.5, "{:?}", pdf.top[0]);
    assert!(pdf.top.windows(2).all(|w| w[0].2 >= w[1].2));
    assert!(pdf.top.iter().map(|t| t.2).sum::<f64>() <= 1.0 + 1e-9);
    assert_eq!(pdf.heatmap.len(), pdf.log_pdf.pixels().len() * 4);
    assert!(pdf.log_range.0 < pdf.log_range.1 && pdf.log_range.0.is_finite());
}

#[test]
fn drawn_samples_pass_their_chi_square_and_every_strategy_estimates_the_power() {
    let (_d, path) = saved(&support::gradient(128, 64), "sky.exr");
    let map = load_map(Some(&path), 3, &Limits::default(), &JobProgress::default()).unwrap();
    let settings = SampleSettings { strategy: Strategy::Env, log2_n: 16, seed: 5, ..Default::default() };
    let s = draw_samples(&map, settings, Default::default(), &JobProgress::default()).unwrap();
    assert_eq!((s.map_id, s.n, s.dirs.len()), (3, 1 << 16, 1 << 16));
    assert!(s.chi2.pass, "p = {}", s.chi2.p_value);
    assert_eq!(s.estimates.len(), Strategy::ALL.len());
    for e in &s.estimates {
        // Within 5 standard errors of the exact power (fixed seed).
        let z = (e.mean - map.stats.total_power).abs() / e.std_error.max(1e-12);
        assert!(z < 5.0, "{}: {} vs {} (z {z:.1})", e.strategy, e.mean, map.stats.total_power);
    }
    let images = &s.images.as_ref().expect("images made on the job").1;
    assert_eq!((images.histogram.0, images.histogram.1), (s.grid.phi_bins, s.grid.cos_theta_bins));
    assert_eq!((images.residual.0, images.residual.1), (map.display.image.width(), map.display.image.height()));
    assert!(s.describe().contains("drawn from env, seed 5"), "{}", s.describe());
    // Samples that pass leave a residual of noise: no cell beyond 6 sigma.
    assert!(s.residual.iter().all(|r| r.abs() < 6.0), "{:?}", s.residual.iter().copied().fold(0.0, f64::max));
    // log2 N is kept to the panel's range.
    assert_eq!(SampleSettings { log2_n: 40, ..settings }.n(), 1 << 20);
    // The panel's two steps (the set first, the estimates after) give the same set and the same
    // estimates as one call.
    let (first, sampler) = draw_samples_first(&map, settings, Default::default(), &JobProgress::default()).unwrap();
    assert!(first.estimates.is_empty() && first.images.is_some());
    assert_eq!((first.dirs.clone(), first.observed.clone()), (s.dirs.clone(), s.observed.clone()));
    let (estimates, stages) = estimate_powers(&map, settings, sampler, &JobProgress::default()).unwrap();
    assert_eq!(stages.len(), Strategy::ALL.len());
    let pairs: Vec<_> =
        estimates.iter().zip(&s.estimates).map(|(a, b)| (a.strategy, a.mean, b.strategy, b.mean)).collect();
    assert!(pairs.iter().all(|p| p.0 == p.2 && p.1 == p.3), "{pairs:?}");
}

/// A sample CSV of `dirs` (and pdfs) as another renderer would write it.
fn write_samples(path: &std::path::Path, dirs: &[glam::Vec3], pdfs: &[f32]) {
    let mut csv = String::from("x,y,z,pdf\n");
    for (d, p) in dirs.iter().zip(pdfs) {
        csv += &format!("{},{},{},{}\n", d.x, d.y, d.z, p);
    }
    std::fs::write(path, csv).unwrap();
}

#[test]
fn a_sample_file_is_checked_and_its_bug_named_and_a_broken_one_is_refused() {
    let (dir, path) = saved(&support::gradient(128, 64), "sky.exr");
    let map = load_map(Some(&path), 4, &Limits::default(), &JobProgress::default()).unwrap();
    let sampler = envscope::sampling::EnvSampler::build(&map.image, map.layout, Strategy::Env, Default::default());
    let drawn = envscope::sampling::draw(&sampler, 100_000, 9);
    // The bug, written here: v flipped (y negated), with the pdf of the unflipped direction.
    let flipped: Vec<glam::Vec3> = drawn.iter().map(|s| s.direction * glam::Vec3::new(1.0, -1.0, 1.0)).collect();
    let pdfs: Vec<f32> = drawn.iter().map(|s| s.pdf).collect();
    let csv = dir.path().join("mine.csv");
    write_samples(&csv, &flipped, &pdfs);
    let settings = SampleSettings::default();
    let s = envscope::model::samples::check_file(&map, &csv, settings, Default::default(), &JobProgress::default())
        .unwrap();
    let c = s.check.as_ref().expect("a file's result carries its check");
    assert_eq!((s.n, c.best_match.as_str()), (100_000, "flip-v"));
    assert!(!s.chi2.pass && s.estimates.is_empty());
    assert!(s.describe().starts_with("mine.csv: 100000 samples") && s.describe().contains("against env"));
    assert_eq!(s.file(), Some(csv.as_path()));
    // Under-sampled where the flipped samples left the bright top.
    assert!(s.residual[..s.grid.phi_bins].iter().sum::<f64>() < 0.0);
    // The unflipped samples with their pdfs are as expected.
    let dirs: Vec<glam::Vec3> = drawn.iter().map(|s| s.direction).collect();
    write_samples(&csv, &dirs, &pdfs);
    let s = envscope::model::samples::check_file(&map, &csv, settings, Default::default(), &JobProgress::default())
        .unwrap();
    assert_eq!(s.check.as_ref().unwrap().best_match, "as-expected");
    assert!(s.check.as_ref().unwrap().pdf.as_ref().unwrap().median_rel_error < 1e-5);
    // A broken file names itself and its line.
    std::fs::write(&csv, "x,y,z\n0,1,0\n0,one,0\n").unwrap();
    let e = envscope::model::samples::check_file(&map, &csv, settings, Default::default(), &JobProgress::default())
        .err()
        .expect("text in a number");
    let text = e.to_string();
    assert!(text.contains("mine.csv") && text.contains("line 3"), "{text}");
    // Cancelled before the check.
    let cancelled = JobProgress::default();
    cancelled.cancel();
    write_samples(&csv, &dirs, &pdfs);
    let e = envscope::model::samples::check_file(&map, &csv, settings, Default::default(), &cancelled).err();
    assert_eq!(e, Some(JobError::Cancelled));
}

#[test]
fn the_preview_worker_accumulates_on_the_cpu_tracer() {
    let env = std::sync::Arc::new(support::gradient(64, 32));
    let mut worker = Preview::start(|| {}, Some("the test keeps the GPU out".into()));
    let mut scene = ScenePick::builtin("balls").current();
    scene.image.width = 32;
    scene.image.height = 24;
    let request = PreviewRequest {
        scene,
        strategy: Default::default(),
        device: Device::Cpu,
        target_spp: 4,
        seed: 1,
        look: Default::default(),
        error_metric: Default::default(),
    };
    worker.request(&request, 1, &env);
    let t0 = Instant::now();
    loop {
        {
            let s = worker.status.lock().unwrap();
            assert!(s.error.is_none(), "{:?}", s.error);
            // The split-sum products are baked after the first image: wait for them too.
            if s.done && s.spp == 4 && !s.baking_products {
                assert!(s.device.starts_with("CPU"), "{}", s.device);
                let images = s.images.as_ref().expect("published");
                assert_eq!((images.width, images.height), (32, 24));
                assert!(images.trace.chunks_exact(4).any(|p| p[0] > 0), "the picture is not black");
                assert!(s.split_relmse.is_some_and(f64::is_finite));
                break;
            }
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "the preview did not reach 4 spp");
        std::thread::sleep(Duration::from_millis(10));
    }
    // Asking for what is shown already changes nothing.
    worker.request(&request, 1, &env);
    assert!(worker.status.lock().unwrap().done);
    // The split-sum error image as FLIP: the same accumulation redrawn, with the FLIP mean.
    let relmse_diff = worker.status.lock().unwrap().images.as_ref().unwrap().diff.clone();
    let flip = PreviewRequest { error_metric: envscope::model::preview::SplitErrorMetric::Flip, ..request.clone() };
    worker.request(&flip, 1, &env);
    let t0 = Instant::now();
    loop {
        {
            let s = worker.status.lock().unwrap();
            if let Some(f) = s.split_flip {
                assert!((0.0..=1.0).contains(&f) && f > 0.0, "FLIP {f}");
                assert_eq!(s.spp, 4, "a metric change keeps the accumulation");
                assert_ne!(s.images.as_ref().unwrap().diff, relmse_diff);
                break;
            }
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "no FLIP image");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn an_orbit_drag_renders_only_the_latest_camera_and_ends_on_the_last() {
    use envscope::model::preview::Orbit;
    let env = std::sync::Arc::new(support::gradient(64, 32));
    let mut worker = Preview::start(|| {}, Some("the test keeps the GPU out".into()));
    let mut scene = ScenePick::builtin("balls").current();
    scene.image.width = 48;
    scene.image.height = 32;
    let request = PreviewRequest {
        scene: scene.clone(),
        strategy: Default::default(),
        device: Device::Cpu,
        target_spp: 16,
        seed: 1,
        look: Default::default(),
        error_metric: Default::default(),
    };
    let wait_for = |worker: &Preview, what: &str, f: &dyn Fn(&envscope::model::preview::PreviewStatus) -> bool| {
        let t0 = Instant::now();
        while !f(&worker.status.lock().unwrap()) {
            assert!(t0.elapsed() < Duration::from_secs(60), "{what}");
            std::thread::sleep(Duration::from_millis(2));
        }
    };
    worker.request(&request, 1, &env);
    // The split-sum products are baked after the first image: the drag starts once they are in.
    wait_for(&worker, "the first view did not finish", &|s| s.done && s.spp == 16 && !s.baking_products);
    let views_before = worker.status.lock().unwrap().views;
    // 50 drag events in a burst, quicker than the worker renders a view: the ones queued
    // behind a newer one are never rendered.
    let mut orbit = Orbit::from_scene(&scene);
    let mut last = request.clone();
    for _ in 0..50 {
        orbit.yaw_deg += 0.8;
        last = PreviewRequest { scene: orbit.apply(&scene), ..request.clone() };
        worker.request(&last, 1, &env);
    }
    let final_serial = worker.serial();
    // Its first picture is the moving camera's draft (no accumulation yet), then the
    // accumulation replaces it.
    wait_for(&worker, "the drag's last view was never shown", &|s| s.shown_serial == final_serial);
    {
        let s = worker.status.lock().unwrap();
        if s.spp == 0 {
            assert!(s.draft, "an image with no samples yet is the draft");
        }
    }
    wait_for(&worker, "the drag's last view did not accumulate", &|s| s.shown_serial == final_serial && s.done);
    assert!(!worker.status.lock().unwrap().draft, "the accumulated view is no draft");
    let s = worker.status.lock().unwrap();
    let views = s.views - views_before;
    assert!((1..=3).contains(&views), "{views} views rendered for a 50-event drag (the latest only)");
    assert_eq!(s.spp, 16, "the last view accumulates to the target");
    assert_eq!(s.split_spp, 4, "the rested view's split-sum image is the full one, not the one-sample draft");
    drop(s);
    // The shown image is the last camera's: the same request again renders nothing new.
    let v = worker.status.lock().unwrap().views;
    worker.request(&last, 1, &env);
    std::thread::sleep(Duration::from_millis(50));
    assert_eq!(worker.status.lock().unwrap().views, v);
}

#[test]
fn a_scene_pick_falls_back_to_balls_and_keeps_the_camera_on_its_orbit() {
    let pick = ScenePick::builtin("no such scene");
    assert_eq!(pick.name, "balls");
    let shipped = envscope::scene::Scene::builtin("balls").unwrap();
    let placed = pick.current();
    for k in 0..3 {
        assert!((placed.camera.position[k] - shipped.camera.position[k]).abs() < 1e-3, "{:?}", placed.camera);
    }
    assert_eq!(placed.camera.target, shipped.camera.target);
}

#[test]
fn maps_too_wide_for_the_apps_work_are_halved_power_preserving_and_say_so() {
    use envscope::model::map::equirect_at_most;
    let img = std::sync::Arc::new(support::hot_texel(1024, 512, 700, 200, 0.5, 1e5));
    let (same, note) = equirect_at_most(&img, 1024);
    assert!(std::sync::Arc::ptr_eq(&same, &img) && note.is_none(), "a map that fits is used as it is");
    let (half, note) = equirect_at_most(&img, 300);
    assert_eq!((half.width(), half.height()), (256, 128), "halved until at most 300 wide");
    let note = note.expect("a reduced map says so");
    assert!(note.contains("256x128") && note.contains("1024x512"), "{note}");
    let power = |i: &envscope::HdrImage| Statistics::of(i, Layout::Equirect).total_power;
    let (before, after) = (power(&img), power(&half));
    assert!((after / before - 1.0).abs() < 1e-4, "power {before} -> {after}");
}

#[test]
fn the_scatter_shows_density_at_a_million_samples_and_dots_at_a_hundred() {
    use envscope::model::samples::{splat, SAMPLE_DOT};
    let (w, h) = (512usize, 256usize);
    let opacity = |img: &[u8], i: usize| (img[4 * i + 1] as f64) / SAMPLE_DOT[1] as f64;
    // 2^20 samples: uniform over the image, ten times denser in the left eighth.
    let mut counts = vec![0u32; w * h];
    let mut rng = 0x1234_5678_9abc_def0u64;
    let mut next = || {
        rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (rng >> 33) as usize
    };
    let n = 1usize << 20;
    for _ in 0..n {
        let dense = next() % 18 < 10; // 10/18 of the samples in 1/8 of the pixels
        let x = if dense { next() % (w / 8) } else { w / 8 + next() % (w - w / 8) };
        counts[(next() % h) * w + x] += 1;
    }
    let mut img = vec![0u8; w * h * 4];
    splat(&mut img, &counts, n);
    let mean_in = |x0: usize, x1: usize| {
        let idx: Vec<usize> = (0..h).flat_map(|y| (x0..x1).map(move |x| y * w + x)).collect();
        idx.iter().map(|&i| opacity(&img, i)).sum::<f64>() / idx.len() as f64
    };
    let (dense, sparse) = (mean_in(0, w / 8), mean_in(w / 8, w));
    assert!(sparse < 0.35, "the sparse region is not a solid blob: mean opacity {sparse:.3}");
    // 35.6 vs 4.1 samples a pixel: 1 - exp(-0.357 m / 8) is 0.80 and 0.17.
    assert!(dense > 0.7 && dense > 3.0 * sparse, "the dense region stands out: {dense:.3} vs {sparse:.3}");
    // A hundred samples: each one a solid dot.
    let mut few = vec![0u32; w * h];
    for k in 0..100 {
        few[(k * 977) % (w * h)] += 1;
    }
    let mut img = vec![0u8; w * h * 4];
    splat(&mut img, &few, 100);
    for k in 0..100 {
        let i = (k * 977) % (w * h);
        assert_eq!(&img[4 * i..4 * i + 3], &SAMPLE_DOT, "sample {k}");
    }
}
