//! The desktop's file dialogs (rfd over the xdg portal), shown on a job's thread. Without a
//! portal rfd answers at once, as if the user had cancelled; an answer that quick is no person
//! closing a dialog, so it is reported as the dialog being unavailable, with the other way to
//! give the file.

use crate::model::jobs::JobError;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Quicker than any person closes a dialog.
const NO_DIALOG: Duration = Duration::from_millis(150);

/// Show a dialog (`show` returns the chosen path); `otherwise` says how else to give it.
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
}
