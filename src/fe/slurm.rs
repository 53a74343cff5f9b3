//! Running the FE jobs of a manifest on a SLURM cluster (`tribo fe-run
//! --executor slurm`): the pending jobs go out as one job array
//! ([`crate::slurm`]); array task i runs `tribo fe-run-task` for job i,
//! which runs that one job exactly like the local executor (fresh attempt
//! folder, verified result, cache) on the storage shared with the
//! submitting host. A task is done when its job's hash has a complete,
//! verified cache entry. The batch folder is `<manifest folder>/slurm/`.

use crate::fe::job::Kinematics;
use crate::fe::manifest::Manifest;
use crate::fe::run::{load_cached, progress_from_csv, ATTEMPT_DIR, LOG_FILE};
pub use crate::slurm::{
    array_spec, check_slurm, queue, BatchState, SlurmError, SlurmOptions, SlurmSummary, Submission,
    ARRAY_TEMPLATE, STATE_FILE, TASKS_FILE,
};
use std::path::{Path, PathBuf};

/// Batch folder name inside the manifest folder.
pub const BATCH_DIR: &str = "slurm";

/// Measured cost of one dolfinx job (gmsh + solver) (docs/cluster.md,
/// "Memory and time per job"): peak resident memory, MB, and CPU time, s,
/// by accuracy level and kinematics. Draft: mean solver CPU of the 100 jobs
/// of the shipped example library (docs/accuracy.md), memory scaled from
/// an example-particle job by the DOF count; the other levels are scaled
/// from draft by the ratios measured between draft and standard jobs.
pub fn measured_job_cost(accuracy: &str, kinematics: Kinematics) -> (f64, f64) {
    const DRAFT: (f64, f64) = (180.0, 59.5);
    // standard over draft, measured on one example-particle job pair
    const STEP: (f64, f64) = (197.4 / 141.4, 75.2 / 13.9);
    let small = match accuracy {
        "draft" => DRAFT,
        "standard" => (DRAFT.0 * STEP.0, DRAFT.1 * STEP.1),
        _ => (DRAFT.0 * STEP.0 * STEP.0, DRAFT.1 * STEP.1 * STEP.1),
    };
    match kinematics {
        Kinematics::Small => small,
        // Finite strain over small strain, both at draft.
        Kinematics::Finite => (small.0 * FINITE_OVER_SMALL.0, small.1 * FINITE_OVER_SMALL.1),
    }
}

/// Finite over small strain at draft: (peak memory ratio, CPU ratio):
/// memory from an example-particle job pair, CPU from the rigid-sphere pair
/// that both completed on the same mesh (docs/validation/finite-strain.md).
const FINITE_OVER_SMALL: (f64, f64) = (162.4 / 141.4, 77.4 / 14.5);

/// Margin of the default memory over [`measured_job_cost`] (other
/// particles and meshes, the other solver).
pub const MEM_MARGIN: f64 = 4.0;
/// Margin of the default wall time over [`measured_job_cost`]'s CPU time
/// (slower orientations and nodes, a shared node).
pub const TIME_MARGIN: f64 = 20.0;

/// Default memory of one task, MB: [`MEM_MARGIN`] × the measured peak,
/// at least 500 MB, rounded up to 100 MB (override with `--mem-per-job`).
pub fn default_mem_mb(accuracy: &str, kinematics: Kinematics) -> u64 {
    let mb = (MEM_MARGIN * measured_job_cost(accuracy, kinematics).0).max(500.0);
    (mb / 100.0).ceil() as u64 * 100
}

/// Default wall time of one task (SLURM syntax): [`TIME_MARGIN`] × the
/// measured CPU time, at least 15 minutes, rounded up to 5 minutes
/// (override with `--time`).
pub fn default_time(accuracy: &str, kinematics: Kinematics) -> String {
    let s = (TIME_MARGIN * measured_job_cost(accuracy, kinematics).1).max(900.0);
    let min = (s / 300.0).ceil() as u64 * 5;
    let (d, h, m) = (min / 1440, min / 60 % 24, min % 60);
    if d > 0 {
        format!("{d}-{h:02}:{m:02}:00")
    } else {
        format!("{h:02}:{m:02}:00")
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_follow_the_measured_cost_with_margin() {
        for level in ["draft", "standard", "fine"] {
            for k in [Kinematics::Small, Kinematics::Finite] {
                let (mb, cpu_s) = measured_job_cost(level, k);
                let mem = default_mem_mb(level, k);
                assert!(
                    mem as f64 >= MEM_MARGIN * mb && mem.is_multiple_of(100),
                    "{level}"
                );
                let t = default_time(level, k);
                let (days, hms) = t.split_once('-').unwrap_or(("0", &t));
                let p: Vec<u64> = hms.split(':').map(|x| x.parse().unwrap()).collect();
                let secs =
                    (days.parse::<u64>().unwrap() * 86400 + p[0] * 3600 + p[1] * 60 + p[2]) as f64;
                assert!(p[0] < 24 && p[1] < 60, "{t}");
                assert!(secs >= TIME_MARGIN * cpu_s && secs >= 900.0, "{level}: {t}");
            }
        }
        // Finer levels never get less.
        let m = |l| default_mem_mb(l, Kinematics::Small);
        assert!(m("draft") <= m("standard") && m("standard") <= m("fine"));
        assert_eq!(default_time("draft", Kinematics::Small), "00:20:00");
    }
}
