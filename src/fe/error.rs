//! Errors of the FE pipeline (prepare, run, post). Each variant names the
//! file, job or program concerned and says what to do about it.

use std::path::PathBuf;

/// An error of the FE pipeline stages (prepare, run, post-processing).
#[derive(Debug, thiserror::Error)]
pub enum FeError {
    /// A file or folder could not be read or written.
    #[error("{action} {path}: {source}")]
    Io {
        /// What was attempted ("cannot write", "cannot read", ...).
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A JSON file (manifest, cached result, status) is malformed.
    #[error("{path} is not a valid {what}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// What the file should have been ("job manifest", "cached job result").
        what: &'static str,
        /// The cause.
        source: serde_json::Error,
    },
    /// A manifest has the wrong format tag or violates an invariant.
    #[error("manifest {path} is invalid: {reason}")]
    BadManifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An external program that a job needs is not installed.
    #[error(
        "program `{program}` (needed by job {job}) was not found{where_}; install it with: {install}"
    )]
    MissingProgram {
        /// The program as the job names it.
        program: String,
        /// The first job that needs it.
        job: String,
        /// " on PATH" or " at that path".
        where_: &'static str,
        /// The command that installs it (Debian).
        install: String,
    },
    /// A job's solver output cannot be turned into a curve.
    #[error("job {job}: {reason}")]
    BadJobResult {
        /// The job id.
        job: String,
        /// What is wrong with its steps.
        reason: String,
    },
    /// Not every job of a manifest has a result, so no library can be built.
    #[error(
        "{} of {total} jobs of manifest {manifest} have no result: {}; run `tribo fe-run` again (failed jobs are retried), or pass --partial to build a library from the orientations that are complete",
        missing.len(),
        missing.join(", ")
    )]
    MissingResults {
        /// The manifest file.
        manifest: PathBuf,
        /// Ids of the jobs without a cached result.
        missing: Vec<String>,
        /// Number of jobs in the manifest.
        total: usize,
    },
    /// The orientation set cannot be paired for Eq. 1 (no antipode found, ...).
    #[error("cannot pair orientations for Eq. 1: {0}")]
    Pairing(String),
    /// The support-orientation set of a particle is inconsistent (checked
    /// before any job folder is written).
    #[error(
        "the support-orientation set of {origin} is inconsistent: {reason}; no job folder was \
         written (Eq. 1 needs every orientation paired with its antipode at the same height)"
    )]
    OrientationSet {
        /// The particle file or set file the orientations come from.
        origin: String,
        /// What is wrong, naming the orientations.
        reason: String,
    },
    /// The finished library failed validation.
    #[error(transparent)]
    Curve(#[from] crate::curves::CurveError),
    /// Another `fe-run` holds the lock of this manifest folder.
    #[error("another `tribo fe-run` ({holder}) is running the jobs of this manifest (lock {path}); wait for it or stop it first")]
    Busy {
        /// The lock file.
        path: PathBuf,
        /// What the lock file says about its holder (`pid N`).
        holder: String,
    },
    /// The batch was stopped by SIGINT/SIGTERM; the running jobs were
    /// killed, finished results are kept.
    #[error("interrupted; rerun to resume ({done} jobs of this batch finished and are cached)")]
    Interrupted {
        /// Jobs of the batch that finished before the interrupt.
        done: usize,
    },
    /// `--solver` names no backend of this build.
    #[error("unknown or unavailable solver backend {name:?}; available: {available}")]
    UnknownSolver {
        /// The requested name.
        name: String,
        /// The backends this build has.
        available: String,
    },
    /// The solver backend failed (missing program, template, output).
    #[error(transparent)]
    Backend(#[from] crate::fe::backend::BackendError),
}

impl FeError {
    /// Shortcut for [`FeError::Io`].
    pub fn io(action: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        FeError::Io {
            action,
            path: path.into(),
            source,
        }
    }
}
