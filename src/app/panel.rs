//! The panel trait: what every tab of the app provides, and the ids that name the tabs.

use super::Shared;
use eframe::egui;
use serde::{Deserialize, Serialize};

/// The app's tabs, in tab order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PanelId {
    Viewer,
    Pdf,
    Samples,
    Mips,
    Lut,
    Preview,
    Convergence,
}

impl PanelId {
    pub const ALL: [PanelId; 7] = [
        PanelId::Viewer,
        PanelId::Pdf,
        PanelId::Samples,
        PanelId::Mips,
        PanelId::Lut,
        PanelId::Preview,
        PanelId::Convergence,
    ];

    /// The tab's title.
    pub fn title(self) -> &'static str {
        match self {
            PanelId::Viewer => "Viewer",
            PanelId::Pdf => "PDF",
            PanelId::Samples => "Samples",
            PanelId::Mips => "Mips",
            PanelId::Lut => "BRDF LUT",
            PanelId::Preview => "Preview",
            PanelId::Convergence => "Convergence",
        }
    }

    /// The name on the command line (`--panel`).
    pub fn cli_name(self) -> &'static str {
        match self {
            PanelId::Viewer => "viewer",
            PanelId::Pdf => "pdf",
            PanelId::Samples => "samples",
            PanelId::Mips => "mips",
            PanelId::Lut => "lut",
            PanelId::Preview => "preview",
            PanelId::Convergence => "convergence",
        }
    }

    pub fn from_cli_name(name: &str) -> Option<PanelId> {
        PanelId::ALL.into_iter().find(|p| p.cli_name() == name)
    }
}

/// One tab: its settings, results, jobs and textures live in the struct that implements this.
///
/// Every frame the shell calls [`Panel::poll`] on every panel, then draws the shown one
/// ([`Panel::controls`] in the side panel, [`Panel::view`] in the centre). Panels read the
/// [`Shared`] state and change settings and results only by pushing commands.
pub trait Panel {
    fn id(&self) -> PanelId;

    /// The tab's title.
    fn title(&self) -> &'static str {
        self.id().title()
    }

    /// The side panel.
    fn controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared);

    /// The central area.
    fn view(&mut self, ui: &mut egui::Ui, shared: &mut Shared);

    /// The panel became the shown one (or a map was loaded while it is): start what it needs
    /// to show something.
    fn needs(&mut self, _shared: &mut Shared) {}

    /// Every frame, shown or not: collect finished jobs, keep workers in step.
    fn poll(&mut self, _shown: bool, _shared: &mut Shared) {}

    /// A new map is loaded: drop what was made of the old one.
    fn map_loaded(&mut self, _shared: &mut Shared) {}

    /// Work of its own that the job registry does not see (a worker thread).
    fn busy(&self, _shown: bool) -> bool {
        false
    }

    /// Screenshot mode: queue the work that gives the panel content (smaller than the
    /// defaults where the defaults are slow in a debug build).
    fn screenshot_setup(&mut self, _shared: &mut Shared) {}

    /// Whether the panel has the content a screenshot should show.
    fn has_content(&self) -> bool {
        true
    }

    /// Whether the panel shows its first result (screenshot mode times it): by default its
    /// content; panels that refine a first image (the Preview) say so earlier.
    fn has_first_result(&self) -> bool {
        self.has_content()
    }
}
