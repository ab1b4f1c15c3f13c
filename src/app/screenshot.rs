//! Screenshot mode (`--screenshot PNG`): once nothing is running and the shown panel has its
//! content, let a few frames settle, grab the window, write the PNG and close; on the way,
//! time the frames drawn with the map loaded.

use super::{AppError, EnvscopeApp};
use eframe::egui;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Longest wait for the panel's content before the shot is taken anyway (and reported).
const TIMEOUT_SECONDS: u64 = 300;

pub(super) struct Screenshot {
    path: PathBuf,
    /// When the map was first drawn, from the process's start.
    first_frame: Option<f64>,
    /// When the shown panel first had its content (nothing running, nothing queued).
    content_ready: Option<f64>,
    /// When each frame before the map was loaded began, from the process's start (what the
    /// window costs while the map decodes).
    frames_before_map: Vec<f64>,
    /// UI time of the frames drawn with the map loaded.
    frame_ms: Vec<f32>,
    /// eframe's CPU time of those frames.
    frame_cpu_ms: Vec<f32>,
    settled_frames: u32,
    requested: bool,
    image: Arc<Mutex<Option<Arc<egui::ColorImage>>>>,
    started: Instant,
    /// Why there will be no screenshot (the map did not load).
    pub(super) failed: Option<String>,
}

impl Screenshot {
    pub(super) fn new(path: PathBuf) -> Screenshot {
        Screenshot {
            path,
            first_frame: None,
            content_ready: None,
            frames_before_map: Vec::new(),
            frame_ms: Vec::new(),
            frame_cpu_ms: Vec::new(),
            settled_frames: 0,
            requested: false,
            image: Default::default(),
            started: crate::process_start(),
            failed: None,
        }
    }
}

fn median_and_max(mut v: Vec<f32>) -> Option<(f32, f32)> {
    v.sort_by(|a, b| a.total_cmp(b));
    Some((*v.get(v.len() / 2)?, *v.last()?))
}

/// One frame of screenshot mode (nothing outside it).
pub(super) fn step(app: &mut EnvscopeApp, ctx: &egui::Context) {
    if app.screenshot.is_none() {
        return;
    }
    let ready =
        app.shared.map.is_some() && !app.busy() && !app.has_pending() && app.panels.get(app.shown).has_content();
    let first_result = app.shared.map.is_some() && app.panels.get(app.shown).has_first_result();
    let (last_ms, last_cpu_ms, map_loaded) = (app.last_frame_ms, app.last_frame_cpu_ms, app.shared.map.is_some());
    // An error on the way (a file given with the shot that did not load, a job that failed)
    // means the shot would not show what was asked for.
    let error = app.shared.toasts.iter().find(|t| t.error).map(|t| match &t.detail {
        Some(d) => format!("{}: {d}", t.text),
        None => t.text.clone(),
    });
    let Some(shot) = &mut app.screenshot else { return };
    if shot.failed.is_none() && !shot.requested {
        shot.failed = error;
    }
    if let Some(why) = shot.failed.take() {
        if let Ok(mut r) = app.screenshot_result.lock() {
            *r = Some(Err(AppError::Screenshot(why)));
        }
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        return;
    }
    let timed_out = shot.started.elapsed().as_secs() > TIMEOUT_SECONDS;
    if first_result {
        shot.content_ready.get_or_insert(shot.started.elapsed().as_secs_f64());
    }
    if (ready || timed_out) && !shot.requested {
        shot.settled_frames += 1;
        if shot.settled_frames >= 3 {
            shot.requested = true;
            let slot = shot.image.clone();
            let c = ctx.clone();
            ctx.request_screenshot(move |img| {
                if let Ok(mut s) = slot.lock() {
                    *s = Some(img);
                }
                c.request_repaint();
            });
        }
        ctx.request_repaint();
    }
    if !map_loaded {
        shot.frames_before_map.push(shot.started.elapsed().as_secs_f64());
    }
    if map_loaded {
        shot.first_frame.get_or_insert(shot.started.elapsed().as_secs_f64());
        shot.frame_ms.push(last_ms);
        shot.frame_cpu_ms.extend(last_cpu_ms);
    }
    let Some(img) = shot.image.lock().ok().and_then(|mut s| s.take()) else { return };
    if let Some((median, max)) = median_and_max(shot.frame_ms.clone()) {
        eprintln!(
            "envscope: map on screen {:.3} s after start; UI time per frame with it: median {median:.2} ms, \
                 max {max:.2} ms over {} frames",
            shot.first_frame.unwrap_or(0.0),
            shot.frame_ms.len()
        );
    }
    if let (Some(first), Some(last)) = (shot.frames_before_map.first(), shot.frames_before_map.last()) {
        eprintln!(
            "envscope: {} frames drawn before the map was loaded, the first {first:.3} s and the last {last:.3} s \
             after start",
            shot.frames_before_map.len()
        );
    }
    if let Some((median, max)) = median_and_max(shot.frame_cpu_ms.clone()) {
        eprintln!(
            "envscope: whole-frame CPU time (eframe: UI, tessellation, paint submission): median {median:.2} ms, \
             max {max:.2} ms"
        );
    }
    if let Some(at) = shot.content_ready {
        let peak = crate::alloc::peak_resident_bytes().map(|b| format!("{:.0} MB", b as f64 / 1e6));
        eprintln!(
            "envscope: the {} panel's first result {at:.3} s after start; peak resident memory {}",
            app.shown.title(),
            peak.unwrap_or_else(|| "unknown".into())
        );
    }
    if let Some(map) = &app.shared.map {
        let stages: Vec<String> = map.stages.iter().map(|(name, s)| format!("{name} {s:.3} s")).collect();
        eprintln!("envscope: map loaded in {:.3} s on its job ({})", map.load_seconds, stages.join(", "));
    }
    let path = shot.path.clone();
    app.panels.preview.report_for_screenshot();
    let result = if timed_out && !ready {
        Err(AppError::Screenshot("timed out waiting for background work".into()))
    } else {
        save_color_image(&path, &img)
    };
    if let Ok(mut r) = app.screenshot_result.lock() {
        *r = Some(result);
    }
    ctx.send_viewport_cmd(egui::ViewportCommand::Close);
}

fn save_color_image(path: &Path, img: &egui::ColorImage) -> Result<PathBuf, AppError> {
    let [w, h] = img.size;
    let bytes: Vec<u8> = img.pixels.iter().flat_map(|c| c.to_array()).collect();
    let out = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
        .ok_or_else(|| AppError::Screenshot(format!("{}: the window image has the wrong size", path.display())))?;
    let mut png = Vec::new();
    out.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| AppError::Screenshot(format!("{}: {e}", path.display())))?;
    crate::io::write_atomic(path, &png).map_err(|e| AppError::Screenshot(e.to_string()))?;
    Ok(path.to_path_buf())
}
