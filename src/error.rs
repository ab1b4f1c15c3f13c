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
         and {max_texels} texels"
    )]
    TooLarge { width: u64, height: u64, texels: u64, max_width: u64, max_height: u64, max_texels: u64 },
    #[error("truncated: {0}")]
    Truncated(String),
    #[error("malformed: {0}")]
    Malformed(String),
    #[error("unsupported: {0}")]
    Unsupported(String),
    #[error("unknown image format {0:?} (expected .hdr, .exr, .png, .jpg, .jpeg, .ktx2 or .dds)")]
    UnknownFormat(String),
    #[error("not a regular file ({0}); envscope reads files, not streams or devices")]
    NotRegularFile(&'static str),
    #[error("the file is {bytes} bytes, more than the {max} bytes an image within the size limits can take")]
    FileTooLarge { bytes: u64, max: u64 },
    #[error("the extension says {extension} but the content is {content}: rename the file to .{suggested}")]
    ExtensionMismatch { extension: String, content: &'static str, suggested: &'static str },
    #[error("{what} needs {} of memory; this machine has {} ({} available)", gb(*needed), gb(*total), gb(*available))]
    OutOfMemory { what: String, needed: u64, total: u64, available: u64 },
    #[error("refusing to overwrite the input {input}: write the output to another file")]
    OverwritesInput { input: PathBuf },
    #[error("{count} non-finite pixels (NaN or Inf) of {pixels}{why}")]
    NonFinite { count: u64, pixels: u64, why: &'static str },
    #[error("OpenEXR: {0}")]
    Exr(String),
    #[error("{0}")]
    Image(String),
    #[error("layout: {0}")]
    Layout(String),
    #[error("{0} cancelled")]
    Cancelled(&'static str),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Products(#[from] MissingProduct),
    #[error(transparent)]
    SizeMismatch(#[from] SizeMismatch),
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Device(#[from] crate::bake::device::DeviceError),
}

/// Two images that cannot be compared pixel by pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("sizes differ: {test_width}x{test_height} vs reference {reference_width}x{reference_height}")]
pub struct SizeMismatch {
    pub test_width: usize,
    pub test_height: usize,
    pub reference_width: usize,
    pub reference_height: usize,
}

/// Bytes as the memory messages print them (GB with one decimal, MB below 1 GB).
fn gb(bytes: u64) -> String {
    if bytes >= 1 << 30 {
        format!("{:.1} GB", bytes as f64 / (1u64 << 30) as f64)
    } else {
        format!("{:.0} MB", bytes as f64 / (1u64 << 20) as f64)
    }
}

/// A name that is none of the accepted values (a strategy, a tone map, a filter).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} {given:?}; expected {expected}")]
pub struct UnknownName {
    pub what: &'static str,
    pub given: String,
    pub expected: String,
}

/// What is wrong with a scene (or a materials list): where, and what.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SceneError {
    #[error("scene JSON: {0}")]
    Json(String),
    /// `at` is the JSON path of the offending value (`spheres[2].material`, `materials[1]`).
    #[error("{at}: {problem}")]
    Field { at: String, problem: String },
}

impl SceneError {
    pub fn field(at: impl Into<String>, problem: impl Into<String>) -> Self {
        SceneError::Field { at: at.into(), problem: problem.into() }
    }

    /// The same problem one level further down a JSON path (`at` prefixed by `outer`).
    pub fn within(self, outer: &str) -> Self {
        match self {
            SceneError::Field { at, problem } if at.is_empty() => SceneError::Field { at: outer.to_string(), problem },
            SceneError::Field { at, problem } => SceneError::Field { at: format!("{outer}.{at}"), problem },
            other => other,
        }
    }
}

/// A baked product that shading needs and a set of products lacks.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MissingProduct {
    #[error("no irradiance cube, which the diffuse material of {owner} needs")]
    Irradiance { owner: String },
    #[error("no BRDF LUT, which the conductor of {owner} needs")]
    BrdfLut { owner: String },
    #[error(
        "specular mip {mip} is missing or was skipped by the bake plan, and the conductor of {owner} \
         (roughness {roughness:.3}) reads it; bake with this scene (--scene) or without one"
    )]
    SpecularMip { owner: String, mip: usize, roughness: f32 },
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
