//! Running the FE jobs of a manifest on a SLURM cluster (`tribo fe-run
//! --executor slurm`): the pending jobs go out as one job array
//! ([`crate::slurm`]); array task i runs `tribo fe-run-task` for job i,
//! which runs that one job exactly like the local executor (fresh attempt
//! folder, verified result, cache) on the storage shared with the
//! submitting host. A task is done when its job's hash has a complete,
//! verified cache entry. The batch folder is `<manifest folder>/slurm/`.

use crate::fe::manifest::Manifest;
use crate::fe::run::{load_cached, progress_from_csv, ATTEMPT_DIR, LOG_FILE};
pub use crate::slurm::{
    array_spec, check_slurm, queue, BatchState, SlurmError, SlurmOptions, SlurmSummary, Submission,
    ARRAY_TEMPLATE, STATE_FILE, TASKS_FILE,
};
use std::path::{Path, PathBuf};

/// Batch folder name inside the manifest folder.
pub const BATCH_DIR: &str = "slurm";

/// Default memory of one task by accuracy level, MB (the solver's peak
/// with a wide margin; override with `--mem-per-job`).
pub fn default_mem_mb(accuracy: &str) -> u64 {
    match accuracy {
        "draft" => 1000,
        "standard" => 2000,
        _ => 4000,
    }
}

/// Default wall time of one task by accuracy level (SLURM syntax).
pub fn default_time(accuracy: &str) -> &'static str {
    match accuracy {
        "draft" => "00:30:00",
        "standard" => "02:00:00",
        _ => "08:00:00",
    }
}

/// The FE side of a batch: a task (job id) is done when its hash is cached.
struct FeWork<'a> {
    manifest: &'a Manifest,
    base: PathBuf,
    results_dir: &'a Path,
}

impl FeWork<'_> {
    fn job(&self, id: &str) -> Option<&crate::fe::manifest::ManifestJob> {
        self.manifest.jobs.iter().find(|j| j.id == id)
    }
}

impl crate::slurm::ArrayWork for FeWork<'_> {
    fn is_done(&self, id: &str) -> bool {
        self.job(id)
            .is_some_and(|j| load_cached(self.results_dir, &j.hash).is_some())
    }

    fn progress(&self, id: &str) -> Option<(f64, String)> {
        let j = self.job(id)?;
        let csv = self.base.join(&j.dir).join(ATTEMPT_DIR).join("steps.csv");
        let Some((k, d, f)) = std::fs::read_to_string(&csv)
            .ok()
            .and_then(|t| progress_from_csv(&t))
        else {
            return Some((0.0, "meshing".into()));
        };
        let frac = (d / j.control.depth_max_m).max(f / j.control.force_target_n);
        Some((
            frac,
            format!("step {k}  d = {:.4} mm  F = {f:.1} N", d * 1e3),
        ))
    }

    fn logs(&self, id: &str) -> Vec<(String, PathBuf)> {
        self.job(id)
            .map(|j| {
                vec![(
                    "job log".to_owned(),
                    self.base.join(&j.dir).join(ATTEMPT_DIR).join(LOG_FILE),
                )]
            })
            .unwrap_or_default()
    }
}

/// Runs every job of `manifest` without a complete cached result as a
/// SLURM job array of `tribo_exe fe-run-task` (jobs with equal hash run
/// once; `time_limit_s` is the per-job limit inside a task) and follows it
/// ([`crate::slurm::run_array`]). `Ok(None)` when `stop()` ended following.
pub fn run_on_slurm(
    manifest: &Manifest,
    manifest_path: &Path,
    results_dir: &Path,
    opts: &SlurmOptions,
    tribo_exe: &Path,
    time_limit_s: Option<f64>,
    stop: &dyn Fn() -> bool,
) -> Result<Option<SlurmSummary>, SlurmError> {
    check_slurm()?;
    let base = Manifest::base_dir(manifest_path);
    let batch = base.join(BATCH_DIR);
    let abs = |p: &Path| -> String {
        std::path::absolute(p)
            .unwrap_or_else(|_| p.to_path_buf())
            .display()
            .to_string()
    };
    let mut cached = 0;
    let mut seen = std::collections::BTreeSet::new();
    let mut pending = Vec::new();
    for j in &manifest.jobs {
        if load_cached(results_dir, &j.hash).is_some() {
            cached += 1;
        } else if seen.insert(j.hash.as_str()) {
            pending.push(j.id.clone());
        }
    }
    let mut command = vec![
        abs(tribo_exe),
        "fe-run-task".into(),
        "--manifest".into(),
        abs(manifest_path),
        "--results".into(),
        abs(results_dir),
        "--tasks".into(),
        abs(&batch.join(TASKS_FILE)),
    ];
    if let Some(t) = time_limit_s {
        command.extend(["--time-limit".into(), t.to_string()]);
    }
    let spec = crate::slurm::ArraySpec {
        batch_dir: batch,
        key: manifest.content_hash(),
        job_name: format!("tribo-{}-{}", manifest.particle_name, manifest.accuracy),
        description: "one FE job (mesh + solve) into the verified result cache".into(),
        command,
    };
    let work = FeWork {
        manifest,
        base: base.to_path_buf(),
        results_dir,
    };
    let summary = crate::slurm::run_array(&spec, &pending, &work, opts, stop)?;
    Ok(summary.map(|mut s| {
        s.cached = cached;
        s
    }))
}

/// The job id of task `task` in the task list `tasks_file`.
pub fn task_job_id(tasks_file: &Path, task: usize) -> Result<String, SlurmError> {
    crate::slurm::task_label(tasks_file, task)
}
