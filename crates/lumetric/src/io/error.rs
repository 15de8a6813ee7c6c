//! The one error type of the [`crate::io`] area.

use std::path::{Path, PathBuf};

/// Why a file could not be read or written.
///
/// Every variant names the file and what was expected, so the message alone
/// tells a user what to fix.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The operating system refused to open or read the file.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The operating system refused to create, write or rename the file.
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The content is none of the image formats read here.
    #[error("{}: not a PNG/BMP/TIFF image", path.display())]
    NotImage {
        /// The file.
        path: PathBuf,
    },
    /// The file starts like the format but its content is broken (e.g. truncated).
    #[error("{}: corrupt or truncated {format} file: {reason}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Format the content claims to be ("PNG", "PFM", "PLY", ...).
        format: &'static str,
        /// What the decoder said.
        reason: String,
    },
    /// A colour image was given where grey was expected.
    #[error("{}: {kind} image, expected grey (pass --grey to convert)", path.display())]
    Colour {
        /// The file.
        path: PathBuf,
        /// What the image is, e.g. "24-bit colour".
        kind: String,
    },
    /// A valid file whose sample type or layout this reader does not take.
    #[error("{}: {got}, expected {want}", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What the file holds.
        got: String,
        /// What would have been accepted.
        want: String,
    },
    /// Frames that cannot form one capture; the message names the offending file.
    #[error("{0}")]
    Stack(#[from] crate::frames::FrameStackError),
    /// A number of the file (a count in its header, its size) is over its limit.
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
    /// A text file cannot be read, is too large or is not UTF-8.
    #[error(transparent)]
    TextFile(#[from] crate::limits::TextFileError),
    /// Data handed to a writer that does not fit the format (e.g. a buffer of the wrong length).
    #[error("{}: cannot write: {reason}", path.display())]
    BadData {
        /// The file that was to be written.
        path: PathBuf,
        /// What is wrong with the data.
        reason: String,
    },
}

impl IoError {
    pub(crate) fn read(path: &Path, source: std::io::Error) -> Self {
        IoError::Read { path: path.to_path_buf(), source }
    }

    pub(crate) fn corrupt(path: &Path, format: &'static str, reason: impl Into<String>) -> Self {
        IoError::Corrupt { path: path.to_path_buf(), format, reason: reason.into() }
    }

    pub(crate) fn bad_data(path: &Path, reason: impl Into<String>) -> Self {
        IoError::BadData { path: path.to_path_buf(), reason: reason.into() }
    }

    /// The file the error is about, when it names one file.
    #[must_use]
    pub fn path(&self) -> Option<&Path> {
        match self {
            IoError::Read { path, .. }
            | IoError::Write { path, .. }
            | IoError::NotImage { path }
            | IoError::Corrupt { path, .. }
            | IoError::Colour { path, .. }
            | IoError::Unsupported { path, .. }
            | IoError::BadData { path, .. } => Some(path),
            IoError::Stack(_) | IoError::Limit(_) | IoError::TextFile(_) => None,
        }
    }
}
