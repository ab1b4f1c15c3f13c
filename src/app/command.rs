//! Every change to the app's settings and results, and the one place they are applied.

use super::dialog::Purpose;
use super::{EnvscopeApp, PanelId};
use crate::model::bake::{BakeSettings, MipLayout, MipProduct};
use crate::model::compare::CompareView;
use crate::model::converge::ConvergeSettings;
use crate::model::display::{Look, LookAround, Projection};
use crate::model::lut::LutSettings;
use crate::model::preview::Orbit;
use crate::model::samples::SampleSettings;
use crate::sampling::Strategy;
use crate::scene::Scene;
use std::path::PathBuf;

use super::panels::{PanZoom, PreviewSettings};

/// A change to the app, queued by a panel (or a test) and applied at the start of the next
/// frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    Open(PathBuf),
    OpenDefault,
    OpenDialog,
    ShowPanel(PanelId),
    SetLook(Look),
    SetProjection(Projection),
    SetLookAround(LookAround),
    SetPanZoom(PanZoom),
    /// Pan and zoom back to fit, look-around back to its start.
    ResetView,
    BuildPdf(Strategy),
    SetSampleSettings(SampleSettings),
    DrawSamples(SampleSettings),
    /// Check another renderer's samples from a CSV (None: ask with a dialog).
    LoadSamples(Option<PathBuf>),
    /// Stop every job (and the preview's reference render or sweep).
    CancelJobs,
    /// Stop one job (its registry id).
    CancelJob(u64),
    DismissToast(usize),
    SetBakeSettings(BakeSettings),
    Bake,
    /// Export the bake into a folder (None: ask with a dialog).
    ExportBake(Option<PathBuf>),
    ShowMip(MipProduct, MipLayout),
    /// Open another baker's cube (.ktx2/.dds) beside the bake and grade both (None: ask with a
    /// dialog).
    OpenBake(Option<PathBuf>),
    /// New LUT options; the LUT is baked again when masking, size or samples changed.
    SetLutSettings(LutSettings),
    SetPreviewSettings(PreviewSettings),
    /// Pick a built-in scene (its materials and camera as shipped).
    PickScene(String),
    /// Material edits of the preview scene.
    SetPreviewScene(Box<Scene>),
    SetOrbit(Orbit),
    RenderReference,
    /// Load a reference image (None: ask with a dialog).
    LoadReference(Option<PathBuf>),
    ClearReference,
    RunAllStrategies,
    CancelPreviewWork,
    SetConvergeSettings(ConvergeSettings),
    RunConvergence,
    /// Write the convergence rows as CSV (None: ask with a dialog).
    ExportCsv(Option<PathBuf>),
    /// The Preview's next light-sampling strategy (in `LightStrategy::ALL` order, wrapping).
    NextStrategy,
    /// Presentation mode on or off: full screen, no side panel, larger labels.
    SetPresentation(bool),
    /// The keyboard-shortcut overlay shown or hidden.
    SetHelp(bool),
    /// The side panel shown or hidden.
    SetControlsShown(bool),
    /// Load an image as B and compare the map with it (None: ask with a dialog).
    OpenCompare(Option<PathBuf>),
    /// Compare the map with mip 0 of its Mips bake.
    CompareBakeMip0,
    /// Close B.
    ClearCompare,
    SetCompareView(CompareView),
    /// The split line's place, a fraction of the view's width.
    SetCompareSplit(f32),
    /// Mark the lights found in the map on the Viewer.
    SetMarkLights(bool),
    /// Show the map with its lights extracted (the residual) as B.
    ExtractLights,
    /// Write residual.exr, lights.json and khr_lights_punctual.json into a folder (None: ask
    /// with a dialog).
    ExportLights(Option<PathBuf>),
}

impl Command {
    /// Commands that work on the loaded map: while a map is loading they wait for it.
    fn needs_map(&self) -> bool {
        matches!(
            self,
            Command::BuildPdf(_)
                | Command::DrawSamples(_)
                | Command::LoadSamples(_)
                | Command::Bake
                | Command::OpenBake(_)
                | Command::RenderReference
                | Command::RunAllStrategies
                | Command::RunConvergence
                | Command::OpenCompare(Some(_))
                | Command::CompareBakeMip0
                | Command::ExtractLights
                | Command::ExportLights(Some(_))
        )
    }
}

/// Apply one command.
pub fn apply(app: &mut EnvscopeApp, c: Command) {
    if c.needs_map() && app.shared.map.is_none() {
        if app.loading() {
            app.shared.push(c);
        }
        return;
    }
    let (shared, panels) = (&mut app.shared, &mut app.panels);
    match c {
        Command::Open(p) => app.open(Some(p)),
        Command::OpenDefault => app.open(None),
        Command::OpenDialog => shared.dialogs.ask(Purpose::OpenMap, &mut shared.jobs),
        Command::ShowPanel(p) => {
            app.shown = p;
            app.panels.get_mut(p).needs(&mut app.shared);
        }
        Command::SetLook(l) => shared.look = l,
        Command::SetProjection(p) => panels.viewer.set_projection(p),
        Command::SetLookAround(l) => panels.viewer.settings.look_around = l,
        Command::SetPanZoom(pz) => panels.viewer.pan_zoom = pz,
        Command::ResetView => panels.viewer.reset_view(),
        Command::BuildPdf(s) => panels.pdf.build(shared, s),
        Command::SetSampleSettings(s) => panels.samples.settings = s,
        Command::DrawSamples(s) => panels.samples.draw(shared, s),
        Command::LoadSamples(Some(p)) => panels.samples.load(shared, p),
        Command::LoadSamples(None) => shared.dialogs.ask(Purpose::LoadSamples, &mut shared.jobs),
        Command::CancelJobs => {
            shared.jobs.cancel_all();
            panels.preview.cancel();
        }
        Command::CancelJob(id) => shared.jobs.cancel(id),
        Command::DismissToast(i) => {
            if i < shared.toasts.len() {
                shared.toasts.remove(i);
            }
        }
        Command::SetBakeSettings(b) => panels.mips.settings = b,
        Command::Bake => panels.mips.bake(shared),
        Command::ExportBake(_) if panels.mips.result.is_none() => {
            shared.toast("nothing to export yet: bake in the Mips tab first", None, false)
        }
        Command::ExportBake(Some(dir)) => panels.mips.export(shared, dir),
        Command::ExportBake(None) => shared.dialogs.ask(Purpose::ExportBake, &mut shared.jobs),
        Command::ShowMip(p, l) => panels.mips.show(p, l),
        Command::OpenBake(Some(path)) => panels.mips.open_bake(shared, path),
        Command::OpenBake(None) => shared.dialogs.ask(Purpose::OpenBake, &mut shared.jobs),
        Command::SetLutSettings(l) => panels.lut.set(shared, l),
        Command::SetPreviewSettings(p) => panels.preview.settings = p,
        Command::PickScene(name) => {
            if name != shared.scene.name {
                shared.scene = crate::model::preview::ScenePick::builtin(&name);
            }
        }
        Command::SetPreviewScene(s) => shared.scene.edited = *s,
        Command::SetOrbit(o) => shared.scene.orbit = o,
        Command::RenderReference => panels.preview.render_reference(shared),
        Command::LoadReference(Some(path)) => panels.preview.load_reference(shared, path),
        Command::LoadReference(None) => shared.dialogs.ask(Purpose::LoadReference, &mut shared.jobs),
        Command::ClearReference => panels.preview.clear_reference(),
        Command::RunAllStrategies => panels.preview.run_all(shared),
        Command::CancelPreviewWork => panels.preview.cancel(),
        Command::SetConvergeSettings(c) => panels.convergence.settings = c,
        Command::RunConvergence => panels.convergence.run(shared),
        Command::ExportCsv(_) if panels.convergence.result.is_none() => {
            shared.toast("nothing to write yet: run the convergence study first", None, false)
        }
        Command::ExportCsv(Some(path)) => panels.convergence.export_csv(shared, path),
        Command::ExportCsv(None) => shared.dialogs.ask(Purpose::ExportCsv, &mut shared.jobs),
        Command::NextStrategy => {
            let all = crate::trace::render::LightStrategy::ALL;
            let p = &mut panels.preview.settings;
            let i = all.iter().position(|s| *s == p.strategy).unwrap_or(0);
            p.strategy = all[(i + 1) % all.len()];
        }
        Command::SetPresentation(on) => app.set_presentation(on),
        Command::SetHelp(on) => app.help = on,
        Command::SetControlsShown(on) => app.controls_shown = on,
        Command::OpenCompare(Some(path)) => panels.viewer.open_compare(shared, path),
        Command::OpenCompare(None) => shared.dialogs.ask(Purpose::OpenCompare, &mut shared.jobs),
        Command::CompareBakeMip0 => panels.viewer.compare_with_bake(shared),
        Command::ClearCompare => panels.viewer.clear_compare(),
        Command::SetCompareView(v) => panels.viewer.settings.compare_view = v,
        Command::SetCompareSplit(f) => panels.viewer.settings.split = f.clamp(0.0, 1.0),
        Command::SetMarkLights(on) => panels.viewer.settings.mark_lights = on,
        Command::ExtractLights => panels.viewer.extract_lights(shared),
        Command::ExportLights(Some(dir)) => panels.viewer.export_lights(shared, dir),
        Command::ExportLights(None) => shared.dialogs.ask(Purpose::ExportLights, &mut shared.jobs),
    }
}
