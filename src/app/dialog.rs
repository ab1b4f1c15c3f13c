//! File dialogs: the desktop's (rfd over the xdg portal, shown on a job's thread) and, where no
//! portal runs (minimal desktops, WSL, containers), envscope's own (egui_file, drawn in the
//! window). Without a portal rfd answers at once, as if the user had cancelled; an answer that
//! quick is no person closing a dialog, so it is taken as the desktop dialog being unavailable:
//! the app says so once and from then on opens its own.
//!
//! Every dialog has a [`Purpose`]; its answer becomes that purpose's command with the path, so
//! the panels only ever see paths.

use super::Command;
use crate::model::jobs::{take_finished, Job, JobError, Jobs};
use eframe::egui;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Quicker than any person closes a dialog.
const NO_DIALOG: Duration = Duration::from_millis(150);

/// Show a desktop dialog (`show` returns the chosen path); `otherwise` says how else to give
/// it. An instant "cancel" is an error: there is no dialog.
pub fn ask(otherwise: &str, show: impl FnOnce() -> Option<PathBuf>) -> Result<Option<PathBuf>, JobError> {
    let t0 = Instant::now();
    let picked = show();
    if picked.is_none() && t0.elapsed() < NO_DIALOG {
        return Err(JobError::Failed(format!(
            "the desktop's file dialog did not open (no xdg-desktop-portal answered); {otherwise}"
        )));
    }
    Ok(picked)
}

/// What a dialog asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    OpenMap,
    /// A second image to compare the map with (B).
    OpenCompare,
    LoadSamples,
    OpenBake,
    LoadReference,
    ExportBake,
    ExportCsv,
    ExportLights,
}

/// What kind of path a purpose needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pick {
    File,
    Folder,
    /// A file to write, with the name offered.
    Save(&'static str),
}

impl Purpose {
    pub fn title(self) -> &'static str {
        match self {
            Purpose::OpenMap => "Open a map",
            Purpose::OpenCompare => "Open an image to compare with the map (B)",
            Purpose::LoadSamples => "Load your renderer's samples (CSV)",
            Purpose::OpenBake => "Open another baker's cube",
            Purpose::LoadReference => "Load a reference image",
            Purpose::ExportBake => "Export the bake into a folder",
            Purpose::ExportCsv => "Write the convergence rows as CSV",
            Purpose::ExportLights => "Export the extracted lights into a folder",
        }
    }

    /// The file extensions offered (lower case; empty: folders).
    pub fn extensions(self) -> &'static [&'static str] {
        match self {
            Purpose::OpenMap | Purpose::OpenCompare => &["exr", "hdr", "png", "jpg", "jpeg", "ktx2", "dds"],
            Purpose::LoadSamples | Purpose::ExportCsv => &["csv"],
            Purpose::OpenBake => &["ktx2", "dds"],
            Purpose::LoadReference => &["exr", "hdr"],
            Purpose::ExportBake | Purpose::ExportLights => &[],
        }
    }

    fn pick(self) -> Pick {
        match self {
            Purpose::ExportBake | Purpose::ExportLights => Pick::Folder,
            Purpose::ExportCsv => Pick::Save("convergence.csv"),
            _ => Pick::File,
        }
    }

    /// How else to give the path, said when no desktop dialog opens.
    fn otherwise(self) -> &'static str {
        match self {
            Purpose::OpenMap => "drop the map on the window, or give it on the command line",
            Purpose::OpenCompare => "give it with `envscope view MAP --compare B`",
            Purpose::LoadSamples => "drop the CSV on the window, or give it with --samples",
            Purpose::OpenBake => "drop the .ktx2 or .dds on the Mips panel, or use `envscope grade-bake MAP FILE`",
            Purpose::LoadReference => "render the reference here instead",
            Purpose::ExportBake => "export with `envscope bake MAP --out DIR` instead",
            Purpose::ExportCsv => "write it with `envscope converge --csv FILE` instead",
            Purpose::ExportLights => "extract with `envscope lights MAP --extract DIR` instead",
        }
    }

    /// The command that carries the answer.
    pub fn command(self, path: PathBuf) -> Command {
        match self {
            Purpose::OpenMap => Command::Open(path),
            Purpose::OpenCompare => Command::OpenCompare(Some(path)),
            Purpose::LoadSamples => Command::LoadSamples(Some(path)),
            Purpose::OpenBake => Command::OpenBake(Some(path)),
            Purpose::LoadReference => Command::LoadReference(Some(path)),
            Purpose::ExportBake => Command::ExportBake(Some(path)),
            Purpose::ExportCsv => Command::ExportCsv(Some(path)),
            Purpose::ExportLights => Command::ExportLights(Some(path)),
        }
    }

    fn matches(self, path: &Path) -> bool {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        self.extensions().contains(&ext.as_str())
    }
}

/// The open dialogs and what is known of the desktop's.
#[derive(Default)]
pub struct Dialogs {
    /// Why the desktop's dialog is not used (once a try showed it missing, or a test said so).
    pub desktop_missing: Option<String>,
    desktop_purpose: Option<Purpose>,
    desktop_job: Option<Job<Option<PathBuf>>>,
    in_app: Option<(Purpose, egui_file::FileDialog)>,
}

impl Dialogs {
    /// Ask for the path of `purpose`: the desktop's dialog, or envscope's own where the desktop
    /// has none. One dialog at a time (a second ask while one is open is ignored).
    pub fn ask(&mut self, purpose: Purpose, jobs: &mut Jobs) {
        if self.is_open() {
            return;
        }
        if self.desktop_missing.is_some() {
            self.open_in_app(purpose);
            return;
        }
        let job = jobs.spawn_quiet("file dialog", move |_| {
            ask(purpose.otherwise(), || {
                let d = rfd::FileDialog::new().set_title(purpose.title());
                match purpose.pick() {
                    Pick::File => d.add_filter(purpose.title(), purpose.extensions()).pick_file(),
                    Pick::Folder => d.pick_folder(),
                    Pick::Save(name) => d.add_filter("CSV", purpose.extensions()).set_file_name(name).save_file(),
                }
            })
        });
        self.desktop_purpose = Some(purpose);
        self.desktop_job = Some(job);
    }

    fn open_in_app(&mut self, purpose: Purpose) {
        let mut d = match purpose.pick() {
            Pick::File => egui_file::FileDialog::open_file(),
            Pick::Folder => egui_file::FileDialog::select_folder(),
            Pick::Save(name) => egui_file::FileDialog::save_file().default_filename(name),
        }
        .title(purpose.title())
        .id(egui::Id::unique(("envscope file dialog", purpose.title())));
        if purpose.pick() == Pick::File {
            d = d.show_files_filter(Box::new(move |p: &Path| purpose.matches(p)));
        }
        d.open();
        self.in_app = Some((purpose, d));
    }

    /// Whether a dialog is open (the desktop's or envscope's).
    pub fn is_open(&self) -> bool {
        self.desktop_purpose.is_some() || self.in_app.is_some()
    }

    /// The purpose of envscope's own dialog when it is open.
    pub fn in_app_purpose(&self) -> Option<Purpose> {
        self.in_app.as_ref().map(|(p, _)| *p)
    }

    /// Set the folder envscope's own dialog shows (tests; a user clicks through folders).
    pub fn set_in_app_folder(&mut self, dir: &Path) {
        if let Some((_, d)) = &mut self.in_app {
            d.set_path(dir);
        }
    }

    /// Collect the desktop dialog's answer. Returns the command to run, and a notice when the
    /// desktop dialog turned out to be missing (envscope's own is open instead).
    pub fn poll(&mut self) -> (Option<Command>, Option<String>) {
        let Some(purpose) = self.desktop_purpose else { return (None, None) };
        let Some(answer) = take_finished(&mut self.desktop_job) else { return (None, None) };
        self.desktop_purpose = None;
        match answer {
            Ok(Some(p)) => (Some(purpose.command(p)), None),
            Ok(None) | Err(JobError::Cancelled) => (None, None),
            Err(JobError::Failed(why)) => {
                self.desktop_missing = Some(why.clone());
                self.open_in_app(purpose);
                (None, Some(why))
            }
        }
    }

    /// Draw envscope's own dialog when open; the command of its answer once chosen.
    pub fn show(&mut self, ctx: &egui::Context) -> Option<Command> {
        let (purpose, d) = self.in_app.as_mut()?;
        d.show(ctx);
        match d.state() {
            egui_file::State::Open => None,
            egui_file::State::Selected => {
                let out = d.path().map(|p| purpose.command(p.to_path_buf()));
                self.in_app = None;
                out
            }
            egui_file::State::Closed | egui_file::State::Cancelled => {
                self.in_app = None;
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_instant_cancel_is_a_missing_dialog_and_a_slow_one_a_person() {
        let e = ask("drop the file on the window", || None).unwrap_err();
        assert!(e.to_string().contains("drop the file on the window"), "{e}");
        let slow = ask("-", || {
            std::thread::sleep(NO_DIALOG + Duration::from_millis(20));
            None
        });
        assert_eq!(slow, Ok(None));
        assert_eq!(ask("-", || Some("a.csv".into())), Ok(Some(PathBuf::from("a.csv"))));
    }

    #[test]
    fn every_purpose_answers_with_its_command_and_filters_its_files() {
        assert_eq!(Purpose::OpenMap.command("a.exr".into()), Command::Open("a.exr".into()));
        assert_eq!(Purpose::ExportBake.command("out".into()), Command::ExportBake(Some("out".into())));
        assert!(Purpose::OpenMap.matches(Path::new("x/Sky.EXR")));
        assert!(!Purpose::OpenMap.matches(Path::new("x/notes.txt")));
        assert!(Purpose::OpenBake.matches(Path::new("b.ktx2")) && !Purpose::OpenBake.matches(Path::new("b.exr")));
    }
}
