//! Reports: plots and tables shared by the stages.

pub mod accuracy;
pub mod doe;
pub mod plot;
pub mod stats;

use std::path::{Path, PathBuf};

/// Errors writing a report's files, shared by the DOE report
/// ([`doe::DoeError`]) and the accuracy report ([`accuracy::AccuracyError`]).
#[derive(Debug, thiserror::Error)]
pub enum ReportFileError {
    /// Writing a file failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Drawing a plot failed.
    #[error("cannot draw {path}: {reason}")]
    Plot {
        /// The image.
        path: PathBuf,
        /// The cause (the drawing backend's message).
        reason: String,
    },
}

impl ReportFileError {
    /// `map_err` adapter: an I/O error on `path`.
    pub fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReportFileError + '_ {
        move |source| ReportFileError::Io {
            path: path.to_owned(),
            source,
        }
    }

    /// Adapter for drawing errors on the image `path` (the backend's message).
    pub fn plot(path: &Path) -> impl Fn(String) -> ReportFileError + '_ {
        move |reason| ReportFileError::Plot {
            path: path.to_owned(),
            reason,
        }
    }
}
