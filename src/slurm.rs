//! Work on a SLURM cluster as one job array: the tasks of a batch go out
//! with `sbatch` from `templates/slurm/array.sbatch`; array task i runs a
//! hidden tribo subcommand with `--task i` on the storage shared with the
//! submitting host, and the submitting tribo follows the array, submits
//! again what ended without a result and reports what keeps failing.
//! `tribo fe-run --executor slurm` ([`crate::fe::slurm`]) and `tribo doe
//! --executor slurm` ([`crate::scene::design_slurm`]) are its two users.
//!
//! # Batch folder
//! `<batch>/` holds `tasks.txt` (task index → task label, one a line),
//! `array-<n>.sbatch` (each submitted script), `logs/task-<array>_<i>.out`
//! and `state.json` ([`BatchState`]: the array ids and how often each task
//! was submitted). A later call reads the state, finds its tasks in
//! `squeue` and submits nothing that is still pending or running.
//!
//! # Following
//! `squeue` is asked first, the work's own result second
//! ([`ArrayWork::is_done`]): a task not in the queue without a result has
//! ended without one (failed, timed out, cancelled with scancel, node lost)
//! and is submitted again, up to [`SlurmOptions::max_submits`] times in
//! all. `sacct` is not needed (it only works with slurmdbd).

use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The sbatch template (tera), `templates/slurm/array.sbatch`.
pub const ARRAY_TEMPLATE: &str = include_str!("../templates/slurm/array.sbatch");
/// Task list file in the batch folder (one task label per line, line i = task i).
pub const TASKS_FILE: &str = "tasks.txt";
/// State file in the batch folder.
pub const STATE_FILE: &str = "state.json";

/// Errors of the SLURM executor; each says what to install, start or fix.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// A SLURM client program is not on PATH.
    #[error("SLURM is not installed here: `{program}` is not on PATH; install the SLURM client (Debian: apt-get install slurm-client; on a cluster: `module load slurm` or log in to a submit host), or run with --executor local")]
    NotInstalled {
        /// The missing program.
        program: String,
    },
    /// The controller does not answer.
    #[error("SLURM is not running or not reachable: `squeue` failed: {message}; start slurmctld and slurmd (a local test cluster: scripts/slurm-local start) and check SLURM_CONF ({conf})")]
    NotRunning {
        /// squeue's output.
        message: String,
        /// The SLURM_CONF in effect.
        conf: String,
    },
    /// sbatch refused the array.
    #[error("sbatch refused the job array {script}: {message}")]
    Submit {
        /// The rendered script.
        script: PathBuf,
        /// sbatch's output.
        message: String,
    },
    /// A batch folder file could not be read or written.
    #[error("{action} {path}: {source}")]
    Io {
        /// What was attempted.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The template failed to render.
    #[error("templates/slurm/array.sbatch: {0}")]
    Template(String),
    /// A bad option value.
    #[error("{0}")]
    Option(String),
}

fn io(action: &'static str, path: &Path, source: std::io::Error) -> SlurmError {
    SlurmError::Io {
        action,
        path: path.to_owned(),
        source,
    }
}

/// Settings of a SLURM batch.
#[derive(Debug, Clone)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// `--time` of one task (SLURM syntax, e.g. `00:30:00`).
    pub time: Option<String>,
    /// Memory of one task, MB.
    pub mem_mb: u64,
    /// Tasks running at the same time (the array's `%N`).
    pub max_parallel: usize,
    /// Submissions of one task in all (first one included).
    pub max_submits: usize,
    /// Shell lines run before tribo in every task (`module load ...`).
    pub setup: Option<String>,
    /// How often squeue is asked.
    pub poll: Duration,
    /// Progress bars on stderr.
    pub show_progress: bool,
}

/// One `sbatch` of (part of) the array.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Submission {
    /// SLURM's array job id.
    pub array_id: String,
    /// Task indices in this submission.
    pub tasks: Vec<usize>,
}

/// What the batch folder remembers between calls.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct BatchState {
    /// Key of the inputs the tasks belong to (an FE batch: the
    /// manifest's content hash; a design: the hash of its runs' inputs).
    #[serde(alias = "manifest_hash")]
    pub key: String,
    /// Label of every task index (FE job id, or design run).
    pub tasks: Vec<String>,
    /// Every sbatch call, in order.
    pub submissions: Vec<Submission>,
}

impl BatchState {
    /// Submissions of task `i` so far.
    pub fn submits_of(&self, i: usize) -> usize {
        self.submissions
            .iter()
            .filter(|s| s.tasks.contains(&i))
            .count()
    }

    /// Array ids of every submission.
    fn array_ids(&self) -> Vec<&str> {
        self.submissions
            .iter()
            .map(|s| s.array_id.as_str())
            .collect()
    }
}

/// What [`run_array`] ended with.
#[derive(Debug, Clone, Default)]
pub struct SlurmSummary {
    /// Results present before the batch (filled in by the caller).
    pub cached: usize,
    /// Tasks that ended with a verified result.
    pub done: Vec<String>,
    /// Tasks that kept failing: job id, submissions, log tail.
    pub failed: Vec<(String, usize, String)>,
    /// Every array job id of this batch (old and new).
    pub array_ids: Vec<String>,
    /// Tasks submitted again after ending without a result.
    pub resubmitted: usize,
    /// Tasks found in flight at the start (submitted by an earlier call).
    pub found_in_flight: usize,
}

impl SlurmSummary {
    /// `N ran on SLURM (a succeeded, b failed, c resubmitted, d found in flight)`.
    pub fn ran_text(&self) -> String {
        format!(
            "{} ran on SLURM ({} succeeded, {} failed, {} resubmitted, {} found in flight)",
            self.done.len() + self.failed.len(),
            self.done.len(),
            self.failed.len(),
            self.resubmitted,
            self.found_in_flight
        )
    }

    /// The array ids, comma separated, or `none`.
    pub fn arrays_text(&self) -> String {
        if self.array_ids.is_empty() {
            "none".into()
        } else {
            self.array_ids.join(", ")
        }
    }
}

/// Checks that the SLURM client is installed and the controller answers.
pub fn check_slurm() -> Result<(), SlurmError> {
    for p in ["sbatch", "squeue", "scancel"] {
        if crate::fe::run::find_program(p).is_none() {
            return Err(SlurmError::NotInstalled { program: p.into() });
        }
    }
    queue().map(|_| ())
}

fn conf_in_effect() -> String {
    std::env::var("SLURM_CONF").unwrap_or_else(|_| "unset: /etc/slurm/slurm.conf".into())
}

/// Runs `cmd` with a time limit; (success, stdout, stderr).
fn run_with_limit(mut cmd: Command, limit: Duration) -> std::io::Result<(bool, String, String)> {
    use std::io::Read;
    let mut child = cmd
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()?;
    let t0 = Instant::now();
    loop {
        if let Some(st) = child.try_wait()? {
            let (mut o, mut e) = (String::new(), String::new());
            if let Some(mut s) = child.stdout.take() {
                let _ = s.read_to_string(&mut o);
            }
            if let Some(mut s) = child.stderr.take() {
                let _ = s.read_to_string(&mut e);
            }
            return Ok((st.success(), o, e));
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return Ok((
                false,
                String::new(),
                format!("no answer within {} s", limit.as_secs()),
            ));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Every task in the queue: `<array id>_<index>` → state code (PD, R, CG, …).
pub fn queue() -> Result<BTreeMap<String, String>, SlurmError> {
    let mut cmd = Command::new("squeue");
    cmd.args(["-h", "-r", "-o", "%i|%t"]);
    let (ok, out, err) =
        run_with_limit(cmd, Duration::from_secs(30)).map_err(|e| SlurmError::NotRunning {
            message: e.to_string(),
            conf: conf_in_effect(),
        })?;
    if !ok {
        return Err(SlurmError::NotRunning {
            message: format!("{}{}", err.trim(), out.trim()),
            conf: conf_in_effect(),
        });
    }
    Ok(out
        .lines()
        .filter_map(|l| {
            let (id, st) = l.trim().split_once('|')?;
            Some((id.to_owned(), st.to_owned()))
        })
        .collect())
}

/// Whether task `i` of array `array_id` is in `queue` (also as part of a
/// not yet expanded pending range like `12_[3-7%2]`).
fn in_queue(queue: &BTreeMap<String, String>, array_id: &str, i: usize) -> bool {
    if queue.contains_key(&format!("{array_id}_{i}")) {
        return true;
    }
    let prefix = format!("{array_id}_[");
    queue.keys().any(|k| {
        k.strip_prefix(&prefix)
            .map(|r| range_contains(r.trim_end_matches(']'), i))
            .unwrap_or(false)
    })
}

/// `3-7%2`, `1,4,9`, `2-5,8` contain `i`?
fn range_contains(spec: &str, i: usize) -> bool {
    let spec = spec.split('%').next().unwrap_or("");
    spec.split(',').any(|part| match part.split_once('-') {
        Some((a, b)) => match (a.parse::<usize>(), b.parse::<usize>()) {
            (Ok(a), Ok(b)) => (a..=b).contains(&i),
            _ => false,
        },
        None => part.parse::<usize>() == Ok(i),
    })
}

/// `'text'` for the shell.
fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Compact array spec of sorted indices: `0-3,7,9-10`.
pub fn array_spec(idx: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut k = 0;
    while k < idx.len() {
        let a = idx[k];
        let mut b = a;
        while k + 1 < idx.len() && idx[k + 1] == b + 1 {
            k += 1;
            b = idx[k];
        }
        parts.push(if a == b {
            a.to_string()
        } else {
            format!("{a}-{b}")
        });
        k += 1;
    }
    parts.join(",")
}

/// What a batch runs: the task subcommand and where its files go.
#[derive(Debug, Clone)]
pub struct ArraySpec {
    /// The batch folder (see the module docs).
    pub batch_dir: PathBuf,
    /// Key of the inputs; a state with another key is a different batch.
    pub key: String,
    /// SLURM job name.
    pub job_name: String,
    /// What the tasks do, for the script's header comment.
    pub description: String,
    /// The task command without `--task` (absolute paths; quoted here).
    pub command: Vec<String>,
}

/// The results side of a batch: what a task label has produced.
pub trait ArrayWork {
    /// Whether the task `label` has left its complete, verified result.
    fn is_done(&self, label: &str) -> bool;
    /// Progress of a running task: fraction in [0, 1] and a message.
    fn progress(&self, _label: &str) -> Option<(f64, String)> {
        None
    }
    /// Further logs of a task shown when it keeps failing: (name, file).
    fn logs(&self, _label: &str) -> Vec<(String, PathBuf)> {
        Vec::new()
    }
}

fn abs(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

fn render(spec: &ArraySpec, opts: &SlurmOptions, tasks: &[usize]) -> Result<String, SlurmError> {
    let array = format!("{}%{}", array_spec(tasks), opts.max_parallel.max(1));
    let command: Vec<String> = spec.command.iter().map(|a| shell_quote(a)).collect();
    let ctx = serde_json::json!({
        "job_name": spec.job_name,
        "description": spec.description,
        "array": array,
        "mem_mb": opts.mem_mb,
        "log_dir": abs(&spec.batch_dir.join("logs")).display().to_string(),
        "partition": opts.partition,
        "account": opts.account,
        "time": opts.time,
        "setup": opts.setup,
        "workdir": shell_quote(&abs(&spec.batch_dir).display().to_string()),
        "command": command.join(" "),
    });
    crate::fe::backend::render_template("slurm/array.sbatch", ARRAY_TEMPLATE, &ctx)
        .map_err(|e| SlurmError::Template(e.to_string()))
}

fn save_state(path: &Path, st: &BatchState) -> Result<(), SlurmError> {
    crate::util::atomic_write_json(path, st).map_err(|e| io("cannot write", path, e))
}

fn submit(
    spec: &ArraySpec,
    opts: &SlurmOptions,
    state: &mut BatchState,
    state_path: &Path,
    tasks: &[usize],
) -> Result<String, SlurmError> {
    let text = render(spec, opts, tasks)?;
    let n = state.submissions.len();
    let sp = spec.batch_dir.join(format!("array-{n}.sbatch"));
    crate::util::atomic_write(&sp, text.as_bytes()).map_err(|e| io("cannot write", &sp, e))?;
    let mut cmd = Command::new("sbatch");
    cmd.arg("--parsable").arg(&sp).current_dir(&spec.batch_dir);
    let (ok, out, err) = run_with_limit(cmd, Duration::from_secs(60))
        .map_err(|e| io("cannot run sbatch for", &sp, e))?;
    if !ok {
        return Err(SlurmError::Submit {
            script: sp,
            message: format!("{}{}", err.trim(), out.trim()),
        });
    }
    let id = out.trim().split(';').next().unwrap_or("").to_owned();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(SlurmError::Submit {
            script: sp,
            message: format!("unexpected answer {:?}", out.trim()),
        });
    }
    state.submissions.push(Submission {
        array_id: id.clone(),
        tasks: tasks.to_vec(),
    });
    save_state(state_path, state)?;
    Ok(id)
}

/// The SLURM log of task `i` in its latest submission.
pub fn task_log(batch: &Path, state: &BatchState, i: usize) -> PathBuf {
    let id = state
        .submissions
        .iter()
        .rev()
        .find(|s| s.tasks.contains(&i))
        .map(|s| s.array_id.clone())
        .unwrap_or_default();
    batch.join("logs").join(format!("task-{id}_{i}.out"))
}

/// Runs the tasks `pending` (labels without a result) as a SLURM job array
/// and follows it until every task has its result or has failed
/// `opts.max_submits` times (see the module docs). `stop()` is polled: when
/// it returns true, following ends (the tasks keep running on the cluster;
/// the next call picks them up) and `Ok(None)` is returned.
pub fn run_array(
    spec: &ArraySpec,
    pending: &[String],
    work: &dyn ArrayWork,
    opts: &SlurmOptions,
    stop: &dyn Fn() -> bool,
) -> Result<Option<SlurmSummary>, SlurmError> {
    check_slurm()?;
    if opts.max_submits == 0 {
        return Err(SlurmError::Option(
            "the submission limit must be ≥ 1".into(),
        ));
    }
    let mut summary = SlurmSummary::default();
    if pending.is_empty() {
        return Ok(Some(summary));
    }
    let batch = &spec.batch_dir;
    std::fs::create_dir_all(batch.join("logs")).map_err(|e| io("cannot create", batch, e))?;
    let state_path = batch.join(STATE_FILE);
    let old: Option<BatchState> = std::fs::read_to_string(&state_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .filter(|s: &BatchState| s.key == spec.key);
    let mut state = match old {
        // The earlier batch's task list still covers everything pending.
        Some(s) if pending.iter().all(|id| s.tasks.contains(id)) => s,
        _ => {
            let s = BatchState {
                key: spec.key.clone(),
                tasks: pending.to_vec(),
                submissions: Vec::new(),
            };
            let tp = batch.join(TASKS_FILE);
            let text: String = s.tasks.iter().map(|t| format!("{t}\n")).collect();
            crate::util::atomic_write(&tp, text.as_bytes())
                .map_err(|e| io("cannot write", &tp, e))?;
            save_state(&state_path, &s)?;
            s
        }
    };
    let tasks = state.tasks.clone();

    let mp = crate::fe::run::progress_bars(opts.show_progress);
    let say = |msg: String| crate::fe::run::say_above(&mp, msg);
    let n = tasks.len();
    let total = mp.add(ProgressBar::new(n as u64));
    total.set_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos}/{len} tasks  {msg}  {elapsed}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    total.set_prefix("slurm");
    let task_style = ProgressStyle::with_template("{prefix:>10} [{bar:30}] {percent:>3}%  {msg}")
        .expect("valid template")
        .progress_chars("=> ");
    let mut bars: BTreeMap<usize, ProgressBar> = BTreeMap::new();
    let mut finished: BTreeMap<usize, bool> = BTreeMap::new();

    // Which tasks were never submitted, or are neither queued nor done?
    let q = queue()?;
    let queued = |q: &BTreeMap<String, String>, st: &BatchState, i: usize| {
        st.array_ids().iter().any(|a| in_queue(q, a, i))
    };
    let mut first: Vec<usize> = Vec::new();
    for (i, label) in tasks.iter().enumerate() {
        if work.is_done(label) {
            continue;
        }
        if queued(&q, &state, i) {
            summary.found_in_flight += 1;
        } else if state.submits_of(i) == 0 {
            first.push(i);
        }
    }
    if summary.found_in_flight > 0 {
        say(format!(
            "found {} tasks of this batch still in the SLURM queue (arrays {}); following them",
            summary.found_in_flight,
            state.array_ids().join(", ")
        ));
    }
    if !first.is_empty() {
        let id = submit(spec, opts, &mut state, &state_path, &first)?;
        say(format!(
            "submitted {} tasks as SLURM array {id} (at most {} at a time; logs {})",
            first.len(),
            opts.max_parallel,
            batch.join("logs").display()
        ));
    }
    loop {
        if stop() {
            total.abandon();
            return Ok(None);
        }
        let q = queue()?;
        let mut again = Vec::new();
        let mut running = 0;
        for (i, id) in tasks.iter().enumerate() {
            if finished.contains_key(&i) {
                continue;
            }
            if queued(&q, &state, i) {
                let st = state
                    .array_ids()
                    .iter()
                    .find_map(|a| q.get(&format!("{a}_{i}")).cloned())
                    .unwrap_or_else(|| "PD".into());
                if st == "R" || st == "CG" {
                    running += 1;
                    let bar = bars.entry(i).or_insert_with(|| {
                        let b = mp.insert_before(&total, ProgressBar::new(1000));
                        b.set_style(task_style.clone());
                        b.set_prefix(id.clone());
                        b
                    });
                    match work.progress(id) {
                        Some((frac, msg)) => {
                            bar.set_position((frac.clamp(0.0, 1.0) * 1000.0) as u64);
                            bar.set_message(msg);
                        }
                        None => bar.set_message("running"),
                    }
                }
                continue;
            }
            // Left the queue: a result, or none.
            if let Some(b) = bars.remove(&i) {
                b.finish_and_clear();
                mp.remove(&b);
            }
            if work.is_done(id) {
                finished.insert(i, true);
                summary.done.push(id.clone());
                total.inc(1);
                say(format!("{id:>10} done (task {i})"));
                continue;
            }
            let k = state.submits_of(i);
            let log = task_log(batch, &state, i);
            if k < opts.max_submits {
                say(format!(
                    "{id:>10} task {i} ended without a verified result (submission {k} of {}); submitting it again (log {})",
                    opts.max_submits,
                    log.display()
                ));
                again.push(i);
            } else {
                finished.insert(i, false);
                total.inc(1);
                let mut tail = format!(
                    "  slurm log {}:\n{}",
                    log.display(),
                    indent(&crate::fe::run::tail_lines(&log, 12))
                );
                for (name, path) in work.logs(id) {
                    tail.push_str(&format!(
                        "\n  {name} {}:\n{}",
                        path.display(),
                        indent(&crate::fe::run::tail_lines(&path, 12))
                    ));
                }
                say(format!("{id:>10} FAILED {k} times; giving up\n{tail}"));
                summary.failed.push((id.clone(), k, tail));
            }
        }
        if !again.is_empty() {
            summary.resubmitted += again.len();
            let id = submit(spec, opts, &mut state, &state_path, &again)?;
            say(format!(
                "resubmitted {} tasks as SLURM array {id}",
                again.len()
            ));
        }
        let ok = finished.values().filter(|v| **v).count();
        total.set_message(format!(
            "{ok} done, {} failed, {running} running",
            finished.len() - ok
        ));
        if finished.len() == n {
            break;
        }
        std::thread::sleep(opts.poll);
    }
    total.finish();
    summary.array_ids = state.array_ids().iter().map(|s| s.to_string()).collect();
    Ok(Some(summary))
}

fn indent(text: &str) -> String {
    text.lines()
        .map(|l| format!("    | {l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The label of task `task` in the task list `tasks_file`.
pub fn task_label(tasks_file: &Path, task: usize) -> Result<String, SlurmError> {
    let text = std::fs::read_to_string(tasks_file).map_err(|e| io("cannot read", tasks_file, e))?;
    text.lines()
        .nth(task)
        .map(|l| l.trim().to_owned())
        .filter(|l| !l.is_empty())
        .ok_or_else(|| {
            SlurmError::Option(format!(
                "task {task} is not in {} ({} tasks)",
                tasks_file.display(),
                text.lines().count()
            ))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_specs_and_pending_ranges() {
        assert_eq!(array_spec(&[0, 1, 2, 3, 7, 9, 10]), "0-3,7,9-10");
        assert_eq!(array_spec(&[5]), "5");
        assert!(range_contains("3-7%2", 5));
        assert!(!range_contains("3-7%2", 8));
        assert!(range_contains("1,4,9", 9));
        let mut q = BTreeMap::new();
        q.insert("12_[3-7%2]".to_string(), "PD".to_string());
        q.insert("12_1".to_string(), "R".to_string());
        assert!(in_queue(&q, "12", 1) && in_queue(&q, "12", 4));
        assert!(!in_queue(&q, "12", 2) && !in_queue(&q, "13", 1));
    }

    #[test]
    fn shell_quoting_survives_quotes_and_spaces() {
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
    }
}
