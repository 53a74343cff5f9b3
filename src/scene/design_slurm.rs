//! A design of experiments on a SLURM cluster (`tribo doe --executor
//! slurm`): one array task per run ([`crate::slurm`]). Scenes have no
//! serialised form the tasks could read back, so every task re-derives its
//! scene from the design inputs (scene files + design arguments) and
//! picks its run by label (`<scene>/seed-<seed>`); the submitter's key of
//! each run, in `<out>/slurm/keys.json`, makes sure both derived the same
//! scene. A task writes one record file, `<out>/slurm/records/<label>.toml`,
//! atomically: the run's [`RunRecord`] and plot samples, or the run's
//! error. TOML, because it keeps NaN (an empty statistics window) where
//! JSON writes null, and writes every f64 so that it reads back bit for
//! bit. The submitter gathers the records into the same report as
//! [`super::design::run_design`].
//!
//! A run is done when its record exists with the current key; a restart
//! reruns no finished run and resubmits nothing still in the queue.

use super::design::{design_runs, run_dir, run_label, DesignError, DoeOptions, DoeOutcome};
use super::pipeline::{run_scene, RunOptions};
use super::Scene;
use crate::report::doe::{write_report, RunRecord, RunSamples};
use crate::slurm::{ArraySpec, ArrayWork, SlurmOptions, SlurmSummary, TASKS_FILE};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Batch folder inside the DOE folder.
pub const BATCH_DIR: &str = "slurm";
/// Run keys of the batch (label → key), written by the submitter.
pub const KEYS_FILE: &str = "keys.json";
/// Folder of the record files inside the batch folder.
pub const RECORDS_DIR: &str = "records";

/// Default memory of one DOE task, MB: the dynamics and a topography grid
/// of a paper scene at the default resolution, with margin.
pub const DEFAULT_MEM_MB: u64 = 2000;
/// Default wall time of one DOE task (SLURM syntax).
pub const DEFAULT_TIME: &str = "02:00:00";

/// What one task leaves: the run's record and samples, or its error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunFile {
    /// [`run_key`] of the run's inputs.
    pub key: String,
    /// Scene name.
    pub scene: String,
    /// Seed of the run.
    pub seed: u64,
    /// Wall time of the run, s.
    pub wall_time_s: f64,
    /// The run's error, when the scene pipeline failed (a result like any
    /// other: reported, not submitted again).
    pub error: Option<String>,
    /// The run's DOE record (without the error).
    pub record: Option<RunRecord>,
    /// The run's plot samples (without the error).
    pub samples: Option<RunSamples>,
}

/// Key of one run's inputs: the complete scene (every default filled in),
/// the project root, whether depth-map files are written, and the tribo
/// version. Equal keys give identical records.
pub fn run_key(run: &Scene, opts: &RunOptions) -> String {
    let root = std::path::absolute(&opts.root).unwrap_or_else(|_| opts.root.clone());
    crate::util::sha256_hex(
        format!(
            "{run:?}\nroot {}\ndepth maps {}\ntribo {}",
            root.display(),
            opts.depth_map_files,
            env!("CARGO_PKG_VERSION")
        )
        .as_bytes(),
    )
}

/// Key of a whole design batch (its runs' keys in order).
pub fn batch_key(scenes: &[Scene], opts: &DoeOptions) -> String {
    let keys: Vec<String> = design_runs(scenes, opts.repeats)
        .iter()
        .map(|r| run_key(r, &opts.run))
        .collect();
    crate::util::sha256_hex(keys.join("\n").as_bytes())
}

/// Whether `out` holds a SLURM batch of exactly this design (so a new call
/// continues it instead of refusing or clearing the folder).
pub fn is_resumable(out: &Path, key: &str) -> bool {
    std::fs::read_to_string(out.join(BATCH_DIR).join(crate::slurm::STATE_FILE))
        .ok()
        .and_then(|t| serde_json::from_str::<crate::slurm::BatchState>(&t).ok())
        .is_some_and(|s| s.key == key)
}

/// The record file of run `label` in the batch folder `batch`.
pub fn record_path(batch: &Path, label: &str) -> PathBuf {
    batch.join(RECORDS_DIR).join(format!("{label}.toml"))
}

/// Writes a record file atomically.
pub fn write_run_file(path: &Path, f: &RunFile) -> Result<(), DesignError> {
    let err = |reason: String| DesignError::Record {
        path: path.to_owned(),
        reason,
    };
    let text = toml::to_string(f).map_err(|e| err(format!("cannot encode the record: {e}")))?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| err(format!("cannot create the folder: {e}")))?;
    }
    crate::util::atomic_write(path, text.as_bytes()).map_err(|e| err(format!("cannot write: {e}")))
}

/// Reads a record file.
pub fn read_run_file(path: &Path) -> Result<RunFile, DesignError> {
    let err = |reason: String| DesignError::Record {
        path: path.to_owned(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read: {e}")))?;
    let mut f: RunFile = toml::from_str(&text).map_err(|e| {
        err(format!(
            "not a run record ({e}); remove it and run the same command again"
        ))
    })?;
    if let Some(r) = &mut f.record {
        r.wall_time_s = f.wall_time_s;
    }
    Ok(f)
}

/// Runs task `task` of a design batch (`tribo doe-run-task`): the run
/// named on line `task` of `tasks_file`, re-derived from `scenes` (the
/// design's scenes with the same overrides as the submitter's), into
/// `out/runs/<scene>/seed-<seed>/`; its record goes to the batch folder.
/// Returns the record file.
pub fn run_design_task(
    scenes: &[Scene],
    out: &Path,
    repeats: usize,
    opts: &RunOptions,
    tasks_file: &Path,
    task: usize,
) -> Result<PathBuf, DesignError> {
    let label = crate::slurm::task_label(tasks_file, task)?;
    let batch = out.join(BATCH_DIR);
    let keys_path = batch.join(KEYS_FILE);
    let keys: BTreeMap<String, String> = std::fs::read_to_string(&keys_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or_else(|| DesignError::Record {
            path: keys_path.clone(),
            reason: "missing or unreadable; it is written by `tribo doe --executor slurm`".into(),
        })?;
    let runs = design_runs(scenes, repeats);
    let run = runs
        .iter()
        .find(|r| run_label(r) == label)
        .ok_or_else(|| DesignError::Record {
            path: tasks_file.to_owned(),
            reason: format!(
                "task {task} is run {label:?}, which this design does not have: the design \
                 arguments differ from the submitter's"
            ),
        })?;
    let key = run_key(run, opts);
    if keys.get(&label) != Some(&key) {
        return Err(DesignError::Record {
            path: keys_path,
            reason: format!(
                "run {label}: the scene derived here differs from the submitter's (a scene file, \
                 the library or tribo changed since the submission); run `tribo doe --executor \
                 slurm` again to resubmit"
            ),
        });
    }
    let rel = run_dir(run);
    let (file, wall) = match run_scene(run, &out.join(&rel), opts) {
        Ok(r) => {
            let (record, samples) = r.doe_record(&rel);
            let wall = record.wall_time_s;
            ((None, Some(record), Some(samples)), wall)
        }
        Err(e) => ((Some(e.to_string()), None, None), 0.0),
    };
    let f = RunFile {
        key,
        scene: run.name.clone(),
        seed: run.seed,
        wall_time_s: wall,
        error: file.0,
        record: file.1,
        samples: file.2,
    };
    let path = record_path(&batch, &label);
    write_run_file(&path, &f)?;
    Ok(path)
}

/// The DOE side of a batch: a run is done when its record has its key.
struct DoeWork {
    batch: PathBuf,
    keys: BTreeMap<String, String>,
}

impl DoeWork {
    fn record(&self, label: &str) -> Option<RunFile> {
        let f = read_run_file(&record_path(&self.batch, label)).ok()?;
        (self.keys.get(label) == Some(&f.key)).then_some(f)
    }
}

impl ArrayWork for DoeWork {
    fn is_done(&self, label: &str) -> bool {
        self.record(label).is_some()
    }
}

/// Runs a design as a SLURM job array: one task per run without a record,
/// each `task_command --tasks <out>/slurm/tasks.txt --task i` (the command
/// re-deriving the same scenes, see [`run_design_task`]), followed to the
/// end; then the report from every record, as [`super::design::run_design`]
/// writes it. A run whose task kept failing is listed in the report with
/// its log tail. `Ok(None)` when `stop()` ended following (the tasks keep
/// running; the same call later picks them up).
pub fn run_design_on_slurm(
    scenes: &[Scene],
    out: &Path,
    opts: &DoeOptions,
    slurm: &SlurmOptions,
    task_command: &[String],
    stop: &dyn Fn() -> bool,
    on_done: &super::design::OnDone<'_>,
) -> Result<Option<(DoeOutcome, SlurmSummary)>, DesignError> {
    crate::slurm::check_slurm()?;
    let batch = std::path::absolute(out.join(BATCH_DIR)).unwrap_or_else(|_| out.join(BATCH_DIR));
    let runs = design_runs(scenes, opts.repeats);
    let keys: BTreeMap<String, String> = runs
        .iter()
        .map(|r| (run_label(r), run_key(r, &opts.run)))
        .collect();
    let keys_path = batch.join(KEYS_FILE);
    std::fs::create_dir_all(&batch).map_err(|e| DesignError::Record {
        path: batch.clone(),
        reason: format!("cannot create the batch folder: {e}"),
    })?;
    crate::util::atomic_write_json(&keys_path, &keys).map_err(|e| DesignError::Record {
        path: keys_path.clone(),
        reason: format!("cannot write: {e}"),
    })?;
    let work = DoeWork {
        batch: batch.clone(),
        keys,
    };
    let labels: Vec<String> = runs.iter().map(run_label).collect();
    let pending: Vec<String> = labels
        .iter()
        .filter(|l| !work.is_done(l))
        .cloned()
        .collect();
    let mut command = task_command.to_vec();
    command.extend([
        "--tasks".into(),
        batch.join(TASKS_FILE).display().to_string(),
    ]);
    let spec = ArraySpec {
        batch_dir: batch.clone(),
        key: batch_key(scenes, opts),
        job_name: "tribo-doe".into(),
        description: "one run of a design of experiments (dynamics + topography)".into(),
        command,
    };
    let Some(mut summary) = crate::slurm::run_array(&spec, &pending, &work, slurm, stop)? else {
        return Ok(None);
    };
    summary.cached = labels.len() - pending.len();

    let mut records = Vec::new();
    let mut samples = Vec::new();
    let mut failures = Vec::new();
    for (run, label) in runs.iter().zip(&labels) {
        match work.record(label) {
            Some(RunFile {
                record: Some(rec),
                samples: Some(smp),
                ..
            }) => {
                on_done(&run.name, run.seed, Ok(&rec));
                records.push(rec);
                samples.push(smp);
            }
            Some(f) => {
                let e = f
                    .error
                    .unwrap_or_else(|| "the record holds neither a result nor an error".into());
                on_done(&run.name, run.seed, Err(&e));
                failures.push((run.name.clone(), run.seed, e));
            }
            None => {
                let e = match summary.failed.iter().find(|f| &f.0 == label) {
                    Some((_, k, tail)) => {
                        format!("the SLURM task ended without a record {k} times:\n{tail}")
                    }
                    None => "the SLURM task left no record".into(),
                };
                on_done(&run.name, run.seed, Err(&e));
                failures.push((run.name.clone(), run.seed, e));
            }
        }
    }
    let files = write_report(out, &opts.title, &records, &samples, &failures)?;
    Ok(Some((
        DoeOutcome {
            runs: records,
            failures,
            files,
        },
        summary,
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::doe::DesignFactors;
    use crate::report::stats::Summary;

    #[test]
    fn record_file_keeps_nan_and_every_bit() {
        let s = Summary::of(&[0.1, 0.2, 1.0 / 3.0]).unwrap();
        let nan = Summary::EMPTY;
        let factors = DesignFactors {
            n_particles: 5,
            v_t_m_per_s: 0.12,
            f_g_n: 300.0,
        };
        let rec = RunRecord {
            fn_n: nan,
            h0_m: s,
            h0dot_m_per_s: s,
            mean_fn_over_fg: f64::NAN,
            momentum_relative_error: 1.234_567_890_123_456_7e-17,
            max_depth_m: Some(2.5e-6),
            steps_accepted: 123,
            wall_time_s: 1.5,
            library: "analytic: x".into(),
            run_dir: "runs/a/seed-7".into(),
            sanity_flags: vec!["no particle touched the specimen".into()],
            ..RunRecord::placeholder("a", factors, 7)
        };
        let smp = RunSamples {
            fn_n: vec![0.0, f64::NAN, 1e-300],
            h0_m: vec![std::f64::consts::PI],
            h0dot_m_per_s: vec![],
        };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r/a/seed-7.toml");
        let f = RunFile {
            key: "k".into(),
            scene: "a".into(),
            seed: 7,
            wall_time_s: 1.5,
            error: None,
            record: Some(rec.clone()),
            samples: Some(smp.clone()),
        };
        write_run_file(&p, &f).unwrap();
        let g = read_run_file(&p).unwrap();
        let (r, s2) = (g.record.unwrap(), g.samples.unwrap());
        assert!(r.fn_n.mean.is_nan() && r.mean_fn_over_fg.is_nan() && r.fn_n.n == 0);
        assert_eq!(r.h0_m, rec.h0_m);
        assert_eq!(
            r.momentum_relative_error.to_bits(),
            rec.momentum_relative_error.to_bits()
        );
        assert_eq!((r.max_depth_m, r.processed_fraction), (Some(2.5e-6), None));
        assert_eq!(r.wall_time_s, 1.5);
        assert_eq!(r.factors, rec.factors);
        assert!(s2.fn_n[1].is_nan() && s2.fn_n[2] == 1e-300 && s2.h0_m == smp.h0_m);
        // An error record round-trips too; garbage is a clear error.
        let e = RunFile {
            error: Some("specimen fell".into()),
            record: None,
            samples: None,
            ..f
        };
        write_run_file(&p, &e).unwrap();
        assert_eq!(read_run_file(&p).unwrap(), e);
        std::fs::write(&p, "key = 3").unwrap();
        let msg = read_run_file(&p).unwrap_err().to_string();
        assert!(
            msg.contains("not a run record") && msg.contains("seed-7.toml"),
            "{msg}"
        );
    }

    #[test]
    fn run_key_follows_every_input() {
        let s = Scene::paper_test(2).unwrap();
        let o = RunOptions::default();
        let k = run_key(&s, &o);
        assert_eq!(k, run_key(&s.clone(), &o));
        let mut t = s.clone();
        t.seed += 1;
        assert_ne!(k, run_key(&t, &o));
        let mut t = s.clone();
        t.operating.travel_m *= 0.5;
        assert_ne!(k, run_key(&t, &o));
        let o2 = RunOptions {
            depth_map_files: !o.depth_map_files,
            ..RunOptions::default()
        };
        assert_ne!(k, run_key(&s, &o2));
    }
}
