//! Typed errors. Every failure that concerns a file carries the file's path, so the CLI can print
//! `error: <file>: <reason>` and the app can show the same text in a notification.

use std::fmt;
use std::path::{Path, PathBuf};

/// What went wrong, independent of which file it concerns. Decoders that work on bytes return
/// this; [`Error`] adds the path.
#[derive(Debug, thiserror::Error)]
pub enum ErrorKind {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("not a valid {format} file: {detail}")]
    BadMagic { format: &'static str, detail: String },
    #[error("zero-sized image ({width}x{height})")]
    ZeroSize { width: u64, height: u64 },
    #[error(
        "image is {width}x{height} ({texels} texels), over the limit of {max_width}x{max_height} \
         and {max_texels} texels (raise it with --max-texels / --max-dim)"
    )]
    TooLarge {
        width: u64,
        height: u64,
        texels: u64,
        max_width: u64,
        max_height: u64,
        max_texels: u64,
    },
    #[error("truncated: {0}")]
    Truncated(String),
    #[error("malformed: {0}")]
    Malformed(String),
    #[error("unsupported: {0}")]
    Unsupported(String),
    #[error("unknown image format {0:?} (expected .hdr, .exr, .png, .jpg or .jpeg)")]
    UnknownFormat(String),
    #[error("OpenEXR: {0}")]
    Exr(String),
    #[error("{0}")]
    Image(String),
    #[error("layout: {0}")]
    Layout(String),
    #[error("{0}")]
    Invalid(String),
}

/// An [`ErrorKind`] about a named file. `Display` is `"<file>: <reason>"`.
#[derive(Debug)]
pub struct Error {
    pub path: PathBuf,
    pub kind: ErrorKind,
}

impl Error {
    pub fn new(path: impl AsRef<Path>, kind: impl Into<ErrorKind>) -> Self {
        Self { path: path.as_ref().to_path_buf(), kind: kind.into() }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.kind)
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.kind)
    }
}

/// Attach a path to a byte-level result.
pub trait WithPath<T> {
    fn with_path(self, path: impl AsRef<Path>) -> Result<T, Error>;
}

impl<T, E: Into<ErrorKind>> WithPath<T> for Result<T, E> {
    fn with_path(self, path: impl AsRef<Path>) -> Result<T, Error> {
        self.map_err(|e| Error::new(path, e.into()))
    }
}
