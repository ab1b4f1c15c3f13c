//! The seven panels, one struct per tab, and the one list the tab bar, the screenshot mode and
//! the tests walk ([`Panels::all`]).

mod convergence;
mod lut;
mod mips;
mod pdf;
mod preview;
mod samples;
mod viewer;

pub use convergence::ConvergencePanel;
pub use lut::LutPanel;
pub use mips::MipsPanel;
pub use pdf::{PdfPanel, PdfSettings};
pub use preview::{PreviewPanel, PreviewSettings};
pub use samples::SamplesPanel;
pub use viewer::{PanZoom, ViewerPanel, ViewerSettings};

use super::{Panel, PanelId, Settings};

/// Every panel of the app.
pub struct Panels {
    pub viewer: ViewerPanel,
    pub pdf: PdfPanel,
    pub samples: SamplesPanel,
    pub mips: MipsPanel,
    pub lut: LutPanel,
    pub preview: PreviewPanel,
    pub convergence: ConvergencePanel,
}

impl Panels {
    /// The panels with their persisted settings.
    pub fn new(s: &Settings) -> Panels {
        Panels {
            viewer: ViewerPanel::new(s.viewer),
            pdf: PdfPanel::new(s.pdf),
            samples: SamplesPanel::new(s.samples),
            mips: MipsPanel::new(s.bake.clone(), s.mip_layout),
            lut: LutPanel::new(s.lut.clone()),
            preview: PreviewPanel::new(s.preview.clone()),
            convergence: ConvergencePanel::new(s.converge.clone()),
        }
    }

    /// Write every panel's settings into `s`.
    pub fn save(&self, s: &mut Settings) {
        s.viewer = self.viewer.settings;
        s.pdf = self.pdf.settings;
        s.samples = self.samples.settings;
        s.bake = self.mips.settings.clone();
        s.mip_layout = self.mips.layout;
        s.lut = self.lut.settings.clone();
        s.preview = self.preview.settings.clone();
        s.converge = self.convergence.settings.clone();
    }

    /// Every panel, in tab order.
    pub fn all(&self) -> [&dyn Panel; 7] {
        [&self.viewer, &self.pdf, &self.samples, &self.mips, &self.lut, &self.preview, &self.convergence]
    }

    /// Every panel, in tab order.
    pub fn all_mut(&mut self) -> [&mut dyn Panel; 7] {
        [
            &mut self.viewer,
            &mut self.pdf,
            &mut self.samples,
            &mut self.mips,
            &mut self.lut,
            &mut self.preview,
            &mut self.convergence,
        ]
    }

    pub fn get(&self, id: PanelId) -> &dyn Panel {
        self.all().into_iter().find(|p| p.id() == id).expect("every id has a panel")
    }

    pub fn get_mut(&mut self, id: PanelId) -> &mut dyn Panel {
        self.all_mut().into_iter().find(|p| p.id() == id).expect("every id has a panel")
    }
}
