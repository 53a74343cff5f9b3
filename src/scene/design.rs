//! Designs of experiments over scenes: the paper's one-factor-at-a-time
//! design (docs/model.md §2.5, built in as `paper`) or any set of scene files, each
//! repeated over K seeds and run N at a time on threads; the report is
//! [`crate::report::doe::write_report`].

use super::pipeline::{run_scene, RunOptions};
use super::{Scene, SceneError};
use crate::report::doe::{write_report, DoeError, ReportFiles, RunRecord, RunSamples};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Errors of a design.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    /// A scene file is invalid.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The design argument names nothing usable.
    #[error("design {design:?}: {reason}")]
    Design {
        /// The argument.
        design: String,
        /// What is wrong and what is accepted.
        reason: String,
    },
    /// The thread pool could not be built.
    #[error("cannot start {jobs} worker threads: {reason}")]
    Threads {
        /// Requested threads.
        jobs: usize,
        /// The cause.
        reason: String,
    },
    /// Writing the report failed.
    #[error(transparent)]
    Report(#[from] DoeError),
    /// The SLURM executor failed.
    #[error(transparent)]
    Slurm(#[from] crate::slurm::SlurmError),
    /// A run record of a SLURM batch cannot be used.
    #[error("{}: {reason}", .path.display())]
    Record {
        /// The record file (or the batch file that names it).
        path: PathBuf,
        /// What is wrong and what to do.
        reason: String,
    },
}

/// The scenes of the paper's design: tests 1…13 of docs/model.md §2.5.
pub fn paper_design() -> Vec<Scene> {
    (1..=13).filter_map(Scene::paper_test).collect()
}

/// Scenes of a design argument: `paper`, a folder (every `*.toml` in it,
/// sorted), or a comma-separated list of scene files.
pub fn load_design(design: &str) -> Result<Vec<Scene>, DesignError> {
    if design == "paper" {
        return Ok(paper_design());
    }
    let path = Path::new(design);
    let files: Vec<PathBuf> = if path.is_dir() {
        let mut v: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| DesignError::Design {
                design: design.into(),
                reason: e.to_string(),
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        v.sort();
        v
    } else {
        design.split(',').map(PathBuf::from).collect()
    };
    if files.is_empty() {
        return Err(DesignError::Design {
            design: design.into(),
            reason: "no scene files; give `paper`, a folder of *.toml scenes or a comma-separated list of scene files".into(),
        });
    }
    let scenes = files
        .iter()
        .map(|f| Scene::load(f))
        .collect::<Result<Vec<_>, _>>()?;
    let mut names: Vec<&str> = scenes.iter().map(|s| s.name.as_str()).collect();
    names.sort();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        return Err(DesignError::Design {
            design: design.into(),
            reason: format!(
                "two scenes are named {:?}; scene names must be unique",
                w[0]
            ),
        });
    }
    Ok(scenes)
}

/// A failed run: (scene, seed, error).
pub type Failure = (String, u64, String);

/// Called after every run with (scene, seed, record or error).
pub type OnDone<'a> = dyn Fn(&str, u64, Result<&RunRecord, &str>) + Sync + 'a;

/// How to run a design.
#[derive(Debug, Clone)]
pub struct DoeOptions {
    /// Runs at a time (threads).
    pub jobs: usize,
    /// Seeds per scene: the scene's seed, seed + 1, …
    pub repeats: usize,
    /// How each scene is run.
    pub run: RunOptions,
    /// Report title.
    pub title: String,
}

/// What a design produced.
#[derive(Debug)]
pub struct DoeOutcome {
    /// The successful runs, in design order (scene, then seed).
    pub runs: Vec<RunRecord>,
    /// Failed runs.
    pub failures: Vec<Failure>,
    /// The report files.
    pub files: ReportFiles,
}

/// The runs of a design: every scene × `repeats` seeds (the scene's seed,
/// seed + 1, …), in design order (scene, then seed).
pub fn design_runs(scenes: &[Scene], repeats: usize) -> Vec<Scene> {
    scenes
        .iter()
        .flat_map(|s| {
            (0..repeats.max(1) as u64).map(move |k| {
                let mut s = s.clone();
                s.seed = s.seed.wrapping_add(k);
                s
            })
        })
        .collect()
}

/// The label of a run, `<scene>/seed-<seed>` (unique within a design).
pub fn run_label(run: &Scene) -> String {
    format!("{}/seed-{}", run.name, run.seed)
}

/// A run's own folder relative to the DOE folder: `runs/<scene>/seed-<seed>`.
pub fn run_dir(run: &Scene) -> String {
    format!("runs/{}", run_label(run))
}

/// Runs every scene × seed, N at a time, each into
/// `out/runs/<scene>/seed-<seed>/`, then writes the report into `out`.
/// A failing run is listed in the report, not fatal; no successful run at
/// all is an error.
pub fn run_design(
    scenes: &[Scene],
    out: &Path,
    opts: &DoeOptions,
    on_done: &OnDone<'_>,
) -> Result<DoeOutcome, DesignError> {
    let jobs = design_runs(scenes, opts.repeats);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()
        .map_err(|e| DesignError::Threads {
            jobs: opts.jobs,
            reason: e.to_string(),
        })?;
    let results: Vec<Result<(RunRecord, RunSamples), Failure>> = pool.install(|| {
        jobs.par_iter()
            .with_max_len(1)
            .map(|s| {
                let rel = run_dir(s);
                let r = run_scene(s, &out.join(&rel), &opts.run)
                    .map(|run| run.doe_record(&rel))
                    .map_err(|e| (s.name.clone(), s.seed, e.to_string()));
                match &r {
                    Ok((rec, _)) => on_done(&s.name, s.seed, Ok(rec)),
                    Err((_, _, e)) => on_done(&s.name, s.seed, Err(e)),
                }
                r
            })
            .collect()
    });
    let mut runs = Vec::new();
    let mut samples = Vec::new();
    let mut failures = Vec::new();
    for r in results {
        match r {
            Ok((rec, smp)) => {
                runs.push(rec);
                samples.push(smp);
            }
            Err(f) => failures.push(f),
        }
    }
    let files = write_report(out, &opts.title, &runs, &samples, &failures)?;
    Ok(DoeOutcome {
        runs,
        failures,
        files,
    })
}
