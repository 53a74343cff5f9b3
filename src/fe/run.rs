//! Running FE jobs (docs/model.md §4): N jobs at a time, each job's commands (mesh,
//! then solve) headless in its folder, with a per-job time limit, progress
//! bars, failure isolation and a content-addressed result cache.
//!
//! # Processes
//! Every command runs in its own process group with stdin closed and
//! stdout+stderr appended to `<job dir>/run.log`. A job over its time limit
//! gets its whole process group killed (SIGKILL). Children also receive
//! SIGKILL when the runner thread that started them dies (Linux
//! `PR_SET_PDEATHSIG`), so a killed `fe-run` leaves no solver behind.
//! Each command gets `LD_LIBRARY_PATH` (the pthread OpenBLAS,
//! 2–5× faster than the reference BLAS), `OPENBLAS_NUM_THREADS=1` and `OMP_NUM_THREADS=1` unless the
//! command sets them itself: one job per core is faster than threads.
//!
//! # Attempts
//! Every attempt of a job runs in a fresh folder `<job dir>/attempt/`
//! (removed and re-created first): the backend writes the job's files
//! there from `<job dir>/job-input.json` and returns the commands, so
//! nothing an earlier attempt left behind can be read as this attempt's
//! output, and no command is ever taken from the manifest (a manifest is
//! data: it names a backend and its version). A result is accepted only
//! after every command exited 0, the deck's status says `completed`, and
//! [`verify_result`] passes (depth strictly increasing, force monotone,
//! the stated stop criterion actually reached).
//!
//! # Cache
//! `results/cache/<job hash>/` holds a finished job's `steps.csv` (the
//! solver's per-step CSV, copied), `result.json` ([`CachedResult`], SI) and
//! `status.json` ([`CacheStatus`]). They are written into a staging folder
//! next to it and moved into place with `rename(2)`, so a full disk or a
//! kill leaves either the old entry or the new one, never a mixture. An
//! entry is never replaced by a worse one (lower final force). A job counts
//! as done only when `status.json` says `complete` and `result.json` parses
//! with the same hash; anything else (a job killed mid-way, a failed or
//! timed-out job) is run again on the next call.

use crate::fe::backend::{Backend, JobInput};
use crate::fe::error::FeError;
use crate::fe::job::{Control, StepRecord};
use crate::fe::manifest::{JobCommand, Manifest, ManifestJob};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::io::Write;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Name of the log file in each job folder.
pub const LOG_FILE: &str = "run.log";
/// Name of the last attempt's outcome in each job folder.
pub const RUN_STATUS_FILE: &str = "run-status.json";
/// Format tag of [`CachedResult`] files.
pub const RESULT_FORMAT: &str = "tribo-fe-result/1";
/// Folder of the pthread OpenBLAS on Debian (2–5× faster than the reference BLAS on these solvers).
pub const OPENBLAS_DIR: &str = "/usr/lib/x86_64-linux-gnu/openblas-pthread";

/// Fresh folder of the current attempt inside each job folder.
pub const ATTEMPT_DIR: &str = "attempt";
/// The job's full [`crate::fe::backend::JobInput`] in its job folder, written
/// by fe-prepare: each attempt's files are rendered from it by the backend.
pub const JOB_INPUT_FILE: &str = "job-input.json";
/// Allowed per-job time limit, s (`--time-limit`).
pub const TIME_LIMIT_RANGE_S: (f64, f64) = (1.0, 30.0 * 86400.0);

/// Checks a per-job time limit in s against [`TIME_LIMIT_RANGE_S`].
pub fn time_limit_from_s(limit_s: f64) -> Result<Duration, String> {
    let (lo, hi) = TIME_LIMIT_RANGE_S;
    if limit_s.is_finite() && (lo..=hi).contains(&limit_s) {
        Ok(Duration::from_secs_f64(limit_s))
    } else {
        Err(format!(
            "--time-limit {limit_s} is outside the allowed range {lo} … {hi} s (a number of seconds per job)"
        ))
    }
}

static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_interrupt(_sig: libc::c_int) {
    INTERRUPTED.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Makes SIGINT and SIGTERM stop a batch cleanly: running jobs are killed,
/// no new one starts, finished results stay cached and [`run_manifest`]
/// returns [`FeError::Interrupted`]. For the command-line tool only.
pub fn install_interrupt_handler() {
    // SAFETY: the handler only stores to an atomic (async-signal-safe).
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_interrupt as *const () as usize;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(libc::SIGINT, &sa, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &sa, std::ptr::null_mut());
    }
}

/// Whether SIGINT/SIGTERM arrived since [`install_interrupt_handler`].
pub fn interrupted() -> bool {
    INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst)
}

/// Environment every solver process gets unless its command sets the variable.
pub fn solver_env_defaults() -> [(&'static str, &'static str); 3] {
    [
        ("LD_LIBRARY_PATH", OPENBLAS_DIR),
        ("OPENBLAS_NUM_THREADS", "1"),
        ("OMP_NUM_THREADS", "1"),
    ]
}

/// One job as the runner sees it: a folder and the commands to run there.
#[derive(Debug, Clone)]
pub struct RunnerJob {
    /// Short id (`o07-cu`), shown on its progress bar.
    pub id: String,
    /// Job folder (absolute or relative to the current folder).
    pub dir: PathBuf,
    /// Commands to run in order; the job stops at the first that fails.
    pub commands: Vec<JobCommand>,
    /// Planned final depth, m (progress = max(depth/this, force/target)).
    pub depth_max_m: f64,
    /// Force target, N.
    pub force_target_n: f64,
}

/// Settings of one batch.
#[derive(Debug, Clone)]
pub struct RunnerOptions {
    /// Jobs running at the same time (≥ 1).
    pub parallel: usize,
    /// Wall-time limit of one job (all its commands together).
    pub time_limit: Option<Duration>,
    /// Per-step CSV (in the job folder) tailed for the progress bars, with
    /// a header naming a depth column (`d_mm`, `depth_m`, ...) and a force
    /// column (`F_N`, `force_n`).
    pub progress_file: String,
    /// Draw progress bars on stderr (hidden anyway when stderr is not a
    /// terminal); job ends are printed either way.
    pub show_progress: bool,
    /// How often running jobs are polled.
    pub poll: Duration,
}

impl Default for RunnerOptions {
    fn default() -> Self {
        RunnerOptions {
            parallel: 1,
            time_limit: None,
            progress_file: "steps.csv".into(),
            show_progress: true,
            poll: Duration::from_millis(200),
        }
    }
}

/// How the commands of a job ended, handed to the completion callback.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CommandsEnded {
    /// Every command exited with status 0.
    AllSucceeded,
    /// This command (display line) exited with this status; later ones did not run.
    Failed {
        /// The command line.
        command: String,
        /// Its exit status as text.
        status: String,
    },
}

/// Final outcome of one job of a batch.
#[derive(Debug, Clone, PartialEq)]
pub enum JobOutcome {
    /// The commands ran and the completion callback accepted the result.
    Succeeded,
    /// A command failed or the result was rejected; `reason` says why.
    Failed {
        /// What went wrong.
        reason: String,
        /// Last lines of the job's log.
        log_tail: String,
    },
    /// The job exceeded the time limit and its process group was killed.
    TimedOut {
        /// The limit, s.
        limit_s: f64,
        /// Last lines of the job's log.
        log_tail: String,
    },
    /// The batch was interrupted while the job ran; it was killed.
    Interrupted,
}

/// A job's outcome with its wall time.
#[derive(Debug, Clone, PartialEq)]
pub struct JobReport {
    /// The job id.
    pub id: String,
    /// What happened.
    pub outcome: JobOutcome,
    /// Wall time of the job's commands, s.
    pub wall_s: f64,
}

/// Outcome of the last attempt, written to `<job dir>/run-status.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct RunStatusFile {
    id: String,
    outcome: String,
    reason: Option<String>,
    wall_s: f64,
}

/// Install command (Debian) for a program a job may name.
pub fn install_hint(program: &str) -> String {
    let base = Path::new(program)
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let pkgs = match base.as_str() {
        "gmsh" => "gmsh",
        "FreeFem++" | "FreeFem++-nw" | "freefem++" => "freefem++ libfreefem++",
        "python3" | "python" => "python3-dolfinx python3-meshio python3-h5py",
        _ => {
            return format!(
                "install `{base}` or correct the command in the job manifest and run `tribo fe-prepare` again"
            )
        }
    };
    format!("apt-get install -y --no-install-recommends {pkgs}")
}

/// Resolves `program` like the shell would: a name containing `/` is a
/// path, anything else is searched on `PATH`. `None` if not executable.
pub fn find_program(program: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let is_exe = |p: &Path| {
        std::fs::metadata(p)
            .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
            .unwrap_or(false)
    };
    if program.contains('/') {
        let p = PathBuf::from(program);
        return is_exe(&p).then_some(p);
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(program))
        .find(|p| is_exe(p))
}

/// Checks that every program the jobs name can be found; the error names
/// the first missing one, the job needing it and its install command.
pub fn check_programs(jobs: &[RunnerJob]) -> Result<(), FeError> {
    let mut seen = BTreeMap::new();
    for j in jobs {
        for c in &j.commands {
            seen.entry(c.program.clone())
                .or_insert_with(|| j.id.clone());
        }
    }
    for (program, job) in seen {
        if find_program(&program).is_none() {
            return Err(FeError::MissingProgram {
                where_: if program.contains('/') {
                    " at that path (or is not executable)"
                } else {
                    " on PATH"
                },
                install: install_hint(&program),
                program,
                job,
            });
        }
    }
    Ok(())
}

/// The last `n` lines of a text file (empty if unreadable).
pub fn tail_lines(path: &Path, n: usize) -> String {
    let text = std::fs::read(path)
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Latest (step count, depth m, force N) of a per-step CSV whose header
/// names a depth column (`d_mm`, `depth_mm`, `d_m`, `depth_m`, `d_um`) and
/// a force column (`F_N`, `force_n`); `None` if there is no data line yet.
pub fn progress_from_csv(text: &str) -> Option<(usize, f64, f64)> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> = lines
        .next()?
        .split(',')
        .map(|s| s.trim().to_ascii_lowercase())
        .collect();
    let (id, scale) = header.iter().enumerate().find_map(|(i, h)| {
        let s = match h.as_str() {
            "d_mm" | "depth_mm" => 1e-3,
            "d_um" | "depth_um" => 1e-6,
            "d_m" | "depth_m" => 1.0,
            _ => return None,
        };
        Some((i, s))
    })?;
    let ifo = header.iter().position(|h| h == "f_n" || h == "force_n")?;
    let rows: Vec<&str> = lines.collect();
    let last = rows.iter().rev().find_map(|l| {
        let f: Vec<&str> = l.split(',').map(str::trim).collect();
        let d = f.get(id)?.parse::<f64>().ok()?;
        let force = f.get(ifo)?.parse::<f64>().ok()?;
        Some((d * scale, force))
    })?;
    Some((rows.len(), last.0, last.1))
}

fn write_run_status(dir: &Path, report: &JobReport) {
    let (outcome, reason) = match &report.outcome {
        JobOutcome::Succeeded => ("succeeded", None),
        JobOutcome::Failed { reason, .. } => ("failed", Some(reason.clone())),
        JobOutcome::TimedOut { limit_s, .. } => (
            "timed_out",
            Some(format!("killed after the {limit_s} s limit")),
        ),
        JobOutcome::Interrupted => ("interrupted", None),
    };
    let s = RunStatusFile {
        id: report.id.clone(),
        outcome: outcome.into(),
        reason,
        wall_s: report.wall_s,
    };
    // Diagnostics only: a failure to write it must not turn a result into an error.
    let _ = crate::util::atomic_write_json(&dir.join(RUN_STATUS_FILE), &s);
}

/// What happened to the commands of one job.
enum Ran {
    Ended(CommandsEnded),
    TimedOut,
    Interrupted,
    SpawnFailed(String),
}

fn run_commands(job: &RunnerJob, opts: &RunnerOptions, bar: &ProgressBar, start: Instant) -> Ran {
    let log_path = job.dir.join(LOG_FILE);
    let open_log = || {
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
    };
    let mut progress_path = job.dir.join(&opts.progress_file);
    let mut last_len = u64::MAX;
    let n_commands = job.commands.len();
    for (i, c) in job.commands.iter().enumerate() {
        // each command's progress file is in its own folder (the bands of a
        // banded job); the bar names the command when there are several
        progress_path = match &c.cwd {
            Some(d) => job.dir.join(d).join(&opts.progress_file),
            None => job.dir.join(&opts.progress_file),
        };
        last_len = u64::MAX;
        let stage = (n_commands > 1).then(|| format!("{}/{n_commands}  ", i + 1));
        let line = c.display_line();
        let mut log = match open_log() {
            Ok(f) => f,
            Err(e) => return Ran::SpawnFailed(format!("cannot open {}: {e}", log_path.display())),
        };
        let _ = writeln!(log, "=== $ {line}");
        let (out, err) = match (log.try_clone(), log.try_clone()) {
            (Ok(a), Ok(b)) => (a, b),
            _ => return Ran::SpawnFailed(format!("cannot share {}", log_path.display())),
        };
        let mut cmd = Command::new(&c.program);
        cmd.args(&c.args)
            .current_dir(match &c.cwd {
                Some(d) => job.dir.join(d),
                None => job.dir.clone(),
            })
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .process_group(0);
        for (k, v) in solver_env_defaults() {
            if !c.env.contains_key(k) {
                cmd.env(k, v);
            }
        }
        cmd.envs(&c.env);
        // SAFETY: the closure only calls async-signal-safe functions
        // (prctl, getppid, _exit). If the runner died between fork and
        // prctl, the signal would never come: the child then exits at once.
        let runner_pid = std::process::id() as libc::pid_t;
        unsafe {
            cmd.pre_exec(move || {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                if libc::getppid() != runner_pid {
                    libc::_exit(137);
                }
                Ok(())
            });
        }
        let mut child = match cmd.spawn() {
            Ok(ch) => ch,
            Err(e) => {
                let msg = if e.kind() == std::io::ErrorKind::NotFound {
                    format!(
                        "`{}` not found ({e}); {}",
                        c.program,
                        install_hint(&c.program)
                    )
                } else {
                    format!("cannot start `{line}`: {e}")
                };
                let _ = writeln!(log, "=== {msg}");
                return Ran::SpawnFailed(msg);
            }
        };
        let pgid = child.id() as i32;
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    let _ = writeln!(log, "=== exit: {status}");
                    if !status.success() {
                        return Ran::Ended(CommandsEnded::Failed {
                            command: line,
                            status: status.to_string(),
                        });
                    }
                    break;
                }
                Ok(None) => {}
                Err(e) => return Ran::SpawnFailed(format!("cannot wait for `{line}`: {e}")),
            }
            if interrupted() {
                // SAFETY: kill(2) on the child's own process group.
                unsafe {
                    libc::kill(-pgid, libc::SIGKILL);
                }
                let _ = child.wait();
                let _ = writeln!(log, "=== killed: batch interrupted");
                return Ran::Interrupted;
            }
            if let Some(limit) = opts.time_limit {
                if start.elapsed() > limit {
                    // SAFETY: kill(2) on the child's own process group.
                    unsafe {
                        libc::kill(-pgid, libc::SIGKILL);
                    }
                    let _ = child.wait();
                    let _ = writeln!(log, "=== killed: time limit {} s", limit.as_secs_f64());
                    return Ran::TimedOut;
                }
            }
            update_bar(bar, job, &progress_path, &mut last_len, stage.as_deref());
            std::thread::sleep(opts.poll);
        }
    }
    update_bar(bar, job, &progress_path, &mut last_len, None);
    Ran::Ended(CommandsEnded::AllSucceeded)
}

/// Shows the last step of `csv` on `bar`, after `stage` (e.g. "2/4  ", the
/// command of a job with several) when given.
fn update_bar(
    bar: &ProgressBar,
    job: &RunnerJob,
    csv: &Path,
    last_len: &mut u64,
    stage: Option<&str>,
) {
    let len = std::fs::metadata(csv).map(|m| m.len()).unwrap_or(0);
    if len == *last_len {
        return;
    }
    *last_len = len;
    let Ok(text) = std::fs::read_to_string(csv) else {
        return;
    };
    if let Some((n, d, f)) = progress_from_csv(&text) {
        let frac = (d / job.depth_max_m)
            .max(f / job.force_target_n)
            .clamp(0.0, 1.0);
        bar.set_position((frac * 1000.0) as u64);
        bar.set_message(format!(
            "{}step {n}  d = {:.4} mm  F = {f:.1} N",
            stage.unwrap_or(""),
            d * 1e3
        ));
    }
}

/// Turns a finished job's outputs in `dir` into its cache entry (the read
/// step of [`run_manifest`], `runner_wall_s` left 0); a failed solve is an
/// error naming its last converged step. `job_id` and `hash` identify the
/// job of `manifest` (solver and version).
pub fn cached_result_of(
    backend: &dyn Backend,
    manifest: &Manifest,
    job_id: &str,
    hash: &str,
    dir: &Path,
    how: &CommandsEnded,
) -> Result<CachedResult, String> {
    let out = backend.read_result(dir).map_err(|e| match how {
        CommandsEnded::Failed { command, status } => {
            format!("`{command}` exited with {status}; {e}")
        }
        CommandsEnded::AllSucceeded => e.to_string(),
    })?;
    let stop_reason = match &out.status {
        crate::fe::backend::JobStatus::Completed { reason } => serde_json::to_value(reason)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default(),
        crate::fe::backend::JobStatus::Failed { reason } => {
            let last = out.steps.last();
            return Err(format!(
                "solver failed: {reason} ({} converged steps, last at d = {:.2} µm, F = {:.1} N)",
                out.steps.len(),
                last.map(|s| s.depth_m * 1e6).unwrap_or(0.0),
                last.map(|s| s.force_n).unwrap_or(0.0)
            ));
        }
    };
    Ok(CachedResult {
        format: RESULT_FORMAT.into(),
        job_id: job_id.to_owned(),
        hash: hash.to_owned(),
        solver: manifest.solver.clone(),
        solver_version: manifest.solver_version.clone(),
        steps: out.steps,
        stop_reason,
        dofs: out.dofs,
        solver_wall_s: out.solver_wall_s,
        solver_cpu_s: out.solver_cpu_s,
        runner_wall_s: 0.0,
        timings: out.timings,
    })
}

/// The progress bars of a batch: on stderr, or hidden (`--no-progress`).
pub(crate) fn progress_bars(show: bool) -> MultiProgress {
    MultiProgress::with_draw_target(if show {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    })
}

/// Job ends are always reported: above the bars, or as plain lines when
/// the bars are hidden.
pub(crate) fn say_above(mp: &MultiProgress, msg: String) {
    if mp.is_hidden() {
        eprintln!("{msg}");
    } else {
        let _ = mp.println(msg);
    }
}

/// Runs `jobs`, `opts.parallel` at a time. After a job's commands end
/// (all succeeded or one failed, not on a timeout), `on_end(job, how, wall_s)` is
/// called in the worker thread: it reads and caches the result and returns
/// `Err(reason)` to mark the job failed. One job's failure never stops the
/// others. Returns one report per job that started, in the order of
/// `jobs` (after an interrupt, jobs that never started have none).
pub fn run_jobs<F>(jobs: &[RunnerJob], opts: &RunnerOptions, on_end: F) -> Vec<JobReport>
where
    F: Fn(&RunnerJob, &CommandsEnded, f64) -> Result<(), String> + Sync,
{
    let mp = progress_bars(opts.show_progress);
    let say = |msg: String| say_above(&mp, msg);
    let total = mp.add(ProgressBar::new(jobs.len() as u64));
    total.set_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos}/{len} jobs  {msg}  {elapsed}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    total.set_prefix("total");
    let job_style =
        ProgressStyle::with_template("{prefix:>10} [{bar:30}] {percent:>3}%  {msg}  {elapsed}")
            .expect("valid template")
            .progress_chars("=> ");

    let queue: Mutex<VecDeque<usize>> = Mutex::new((0..jobs.len()).collect());
    let reports: Mutex<Vec<Option<JobReport>>> = Mutex::new(vec![None; jobs.len()]);
    let counts = Mutex::new((0usize, 0usize));
    let workers = opts.parallel.max(1).min(jobs.len().max(1));
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                if interrupted() {
                    break;
                }
                let Some(i) = queue.lock().expect("queue lock").pop_front() else {
                    break;
                };
                let job = &jobs[i];
                let bar = mp.insert_before(&total, ProgressBar::new(1000));
                bar.set_style(job_style.clone());
                bar.set_prefix(job.id.clone());
                bar.set_message("starting");
                let start = Instant::now();
                let ran = run_commands(job, opts, &bar, start);
                let wall_s = start.elapsed().as_secs_f64();
                let log_path = job.dir.join(LOG_FILE);
                let outcome = match ran {
                    Ran::Ended(how) => match on_end(job, &how, wall_s) {
                        Ok(()) => JobOutcome::Succeeded,
                        Err(reason) => JobOutcome::Failed {
                            reason,
                            log_tail: tail_lines(&log_path, 20),
                        },
                    },
                    Ran::TimedOut => JobOutcome::TimedOut {
                        limit_s: opts.time_limit.map(|d| d.as_secs_f64()).unwrap_or(0.0),
                        log_tail: tail_lines(&log_path, 20),
                    },
                    Ran::SpawnFailed(reason) => JobOutcome::Failed {
                        reason,
                        log_tail: tail_lines(&log_path, 20),
                    },
                    Ran::Interrupted => JobOutcome::Interrupted,
                };
                let report = JobReport {
                    id: job.id.clone(),
                    outcome,
                    wall_s,
                };
                write_run_status(&job.dir, &report);
                bar.finish_and_clear();
                mp.remove(&bar);
                {
                    let mut c = counts.lock().expect("count lock");
                    match &report.outcome {
                        JobOutcome::Succeeded => {
                            c.0 += 1;
                            say(format!(
                                "{:>10} done in {wall_s:.1} s ({}/{} of this batch)",
                                job.id,
                                c.0 + c.1,
                                jobs.len()
                            ));
                        }
                        JobOutcome::Failed { reason, log_tail } => {
                            c.1 += 1;
                            say(format!(
                                "{:>10} FAILED after {wall_s:.1} s: {reason}\n  log {}:\n{}",
                                job.id,
                                log_path.display(),
                                indent(log_tail)
                            ));
                        }
                        JobOutcome::TimedOut { limit_s, log_tail } => {
                            c.1 += 1;
                            say(format!(
                                "{:>10} TIMED OUT (limit {limit_s} s), process group killed\n  log {}:\n{}",
                                job.id,
                                log_path.display(),
                                indent(log_tail)
                            ));
                        }
                        JobOutcome::Interrupted => {
                            say(format!("{:>10} killed: interrupted", job.id));
                        }
                    }
                    total.set_message(format!("{} ok, {} failed", c.0, c.1));
                    total.inc(1);
                }
                reports.lock().expect("report lock")[i] = Some(report);
            });
        }
    });
    total.finish();
    reports
        .into_inner()
        .expect("report lock")
        .into_iter()
        .flatten()
        .collect()
}

fn indent(text: &str) -> String {
    text.lines()
        .map(|l| format!("    | {l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A finished job's result as stored in the cache (SI units).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CachedResult {
    /// Always [`RESULT_FORMAT`].
    pub format: String,
    /// Job id at the time it ran (informative; the key is the hash).
    pub job_id: String,
    /// The job's content hash.
    pub hash: String,
    /// Backend name.
    pub solver: String,
    /// Backend (solver) version.
    pub solver_version: String,
    /// Converged load steps (raw, before the monotone filter).
    pub steps: Vec<StepRecord>,
    /// Why the load stepping stopped (`force_target`, `depth_limit`).
    pub stop_reason: String,
    /// Unknowns of the discrete problem.
    pub dofs: usize,
    /// Solver wall time as the deck measured it, s.
    pub solver_wall_s: f64,
    /// Solver CPU time, s.
    pub solver_cpu_s: f64,
    /// Wall time of all the job's commands (mesh + solve) as the runner measured it, s.
    pub runner_wall_s: f64,
    /// Backend-specific timings and counters.
    #[serde(default)]
    pub timings: serde_json::Value,
}

/// Marker written last into a cache folder.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CacheStatus {
    /// `complete`.
    pub status: String,
    /// The job's content hash.
    pub hash: String,
    /// Job id at the time it ran.
    pub job_id: String,
    /// Seconds since the Unix epoch when it was stored.
    pub stored_unix_s: u64,
}

/// `results_dir/cache/<hash>`.
pub fn cache_dir(results_dir: &Path, hash: &str) -> PathBuf {
    results_dir.join("cache").join(hash)
}

/// The complete cached result of the job with `hash`, or `None` if there
/// is none (or only an incomplete one).
pub fn load_cached(results_dir: &Path, hash: &str) -> Option<CachedResult> {
    let dir = cache_dir(results_dir, hash);
    if !dir.exists() {
        recover_replaced(results_dir, hash);
    }
    let status: CacheStatus =
        serde_json::from_str(&std::fs::read_to_string(dir.join("status.json")).ok()?).ok()?;
    if status.status != "complete" || status.hash != hash {
        return None;
    }
    let r: CachedResult =
        serde_json::from_str(&std::fs::read_to_string(dir.join("result.json")).ok()?).ok()?;
    (r.hash == hash && r.format == RESULT_FORMAT).then_some(r)
}

/// Name prefix of an entry moved aside while its replacement moves in.
const REPLACED_PREFIX: &str = ".replaced-";
/// Name prefix of a cache entry being written.
const STAGING_PREFIX: &str = ".staging-";

/// Puts back an entry moved aside by a [`store_cached`] that died between
/// its two renames (so that moment loses nothing either).
fn recover_replaced(results_dir: &Path, hash: &str) {
    let cache = results_dir.join("cache");
    let Ok(rd) = std::fs::read_dir(&cache) else {
        return;
    };
    let prefix = format!("{REPLACED_PREFIX}{hash}-");
    for e in rd.flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::rename(e.path(), cache_dir(results_dir, hash));
            return;
        }
    }
}

/// What [`store_cached_checked`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Stored {
    /// The result is now the cache entry in this folder.
    New(PathBuf),
    /// The existing entry (in this folder) reaches a higher force and was
    /// kept; `reason` compares the two.
    KeptExisting {
        /// The entry's folder.
        dir: PathBuf,
        /// Final forces of both.
        reason: String,
    },
}

/// Final force of a result, N (0 without steps).
fn final_force_n(r: &CachedResult) -> f64 {
    r.steps.last().map(|s| s.force_n).unwrap_or(0.0)
}

/// Stores `result` in the cache (see [`store_cached_checked`]) and returns
/// the entry's folder.
pub fn store_cached(
    results_dir: &Path,
    result: &CachedResult,
    steps_csv: Option<&Path>,
) -> Result<PathBuf, FeError> {
    match store_cached_checked(results_dir, result, steps_csv)? {
        Stored::New(d) | Stored::KeptExisting { dir: d, .. } => Ok(d),
    }
}

/// Stores `result` in the cache: `steps.csv` (copied from `steps_csv`, if
/// given), `result.json`, then `status.json` into a staging folder, moved
/// into place by rename. A complete existing entry with a higher final
/// force is kept (a cache entry is never replaced by a worse one). On any
/// write error (a full disk) the staging folder is removed and the old
/// entry, if any, is untouched.
pub fn store_cached_checked(
    results_dir: &Path,
    result: &CachedResult,
    steps_csv: Option<&Path>,
) -> Result<Stored, FeError> {
    let dir = cache_dir(results_dir, &result.hash);
    if let Some(old) = load_cached(results_dir, &result.hash) {
        if final_force_n(&old) > final_force_n(result) {
            return Ok(Stored::KeptExisting {
                reason: format!(
                    "the cached entry reaches {:.1} N, this result only {:.1} N",
                    final_force_n(&old),
                    final_force_n(result)
                ),
                dir,
            });
        }
    }
    let cache = results_dir.join("cache");
    std::fs::create_dir_all(&cache).map_err(|e| FeError::io("cannot create", &cache, e))?;
    let tag = format!(
        "{}-{}-{:?}",
        result.hash,
        std::process::id(),
        std::thread::current().id()
    )
    .replace(|c: char| !c.is_ascii_alphanumeric() && c != '-', "");
    let staging = cache.join(format!("{STAGING_PREFIX}{tag}"));
    let write_all = || -> Result<(), FeError> {
        let _ = std::fs::remove_dir_all(&staging);
        std::fs::create_dir_all(&staging).map_err(|e| FeError::io("cannot create", &staging, e))?;
        if let Some(src) = steps_csv {
            let bytes = std::fs::read(src).map_err(|e| FeError::io("cannot read", src, e))?;
            let dst = staging.join("steps.csv");
            crate::util::atomic_write(&dst, &bytes)
                .map_err(|e| FeError::io("cannot write", &dst, e))?;
        }
        let rp = staging.join("result.json");
        crate::util::atomic_write_json(&rp, result)
            .map_err(|e| FeError::io("cannot write", &rp, e))?;
        let status = CacheStatus {
            status: "complete".into(),
            hash: result.hash.clone(),
            job_id: result.job_id.clone(),
            stored_unix_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0),
        };
        let sp = staging.join("status.json");
        crate::util::atomic_write_json(&sp, &status)
            .map_err(|e| FeError::io("cannot write", &sp, e))?;
        // The staged copy must read back as the result it holds.
        let back: CachedResult = std::fs::read_to_string(&rp)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .ok_or_else(|| {
                FeError::io(
                    "cannot read back",
                    &rp,
                    std::io::Error::other("staged result does not parse"),
                )
            })?;
        if &back != result {
            return Err(FeError::io(
                "cannot read back",
                &rp,
                std::io::Error::other("staged result differs from the one written"),
            ));
        }
        if dir.exists() {
            let aside = cache.join(format!("{REPLACED_PREFIX}{tag}"));
            std::fs::rename(&dir, &aside).map_err(|e| FeError::io("cannot move aside", &dir, e))?;
            if let Err(e) = std::fs::rename(&staging, &dir) {
                let _ = std::fs::rename(&aside, &dir);
                return Err(FeError::io("cannot move into place", &dir, e));
            }
            let _ = std::fs::remove_dir_all(&aside);
        } else {
            std::fs::rename(&staging, &dir)
                .map_err(|e| FeError::io("cannot move into place", &dir, e))?;
        }
        Ok(())
    };
    match write_all() {
        Ok(()) => Ok(Stored::New(dir)),
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            Err(e)
        }
    }
}

/// The job a finished attempt belongs to, for [`accept_result`].
#[derive(Debug, Clone, Copy)]
pub struct AcceptJob<'a> {
    /// Job id (for messages).
    pub id: &'a str,
    /// The job's content hash.
    pub hash: &'a str,
    /// The job's load control (what [`verify_result`] checks against).
    pub control: &'a Control,
}

/// The one way a finished job's result enters the cache, for every caller
/// (`fe-run` on either executor, the accuracy report's direct jobs): no
/// command failed (whatever the folder holds), the result carries the
/// job's hash, and [`verify_result`] passes against the job's control; it
/// is then stored with [`store_cached_checked`] (with `progress_csv` if
/// that file exists). `read` turns the attempt's outputs into the result
/// (`runner_wall_s` is set to `wall_s` here); after a failed command it is
/// only asked for a detail for the message.
pub fn accept_result(
    results_dir: &Path,
    job: &AcceptJob<'_>,
    how: &CommandsEnded,
    wall_s: f64,
    progress_csv: &Path,
    read: &dyn Fn() -> Result<CachedResult, String>,
) -> Result<(), String> {
    if let CommandsEnded::Failed { command, status } = how {
        let detail = read().err().map(|e| format!("; {e}")).unwrap_or_default();
        return Err(format!("`{command}` exited with {status}{detail}"));
    }
    let mut result = read()?;
    result.runner_wall_s = wall_s;
    if result.hash != job.hash {
        return Err(format!(
            "result hash {} does not match the job hash {}",
            result.hash, job.hash
        ));
    }
    verify_result(&result, job.control).map_err(|e| format!("result rejected: {e}"))?;
    let csv = progress_csv.exists().then_some(progress_csv);
    match store_cached_checked(results_dir, &result, csv)
        .map_err(|e| format!("cannot store the result in the cache: {e}"))?
    {
        Stored::New(_) => Ok(()),
        Stored::KeptExisting { reason, .. } => {
            eprintln!("{:>10} kept its cached result: {reason}", job.id);
            Ok(())
        }
    }
}

/// Checks a solver's steps against its job's load control: at least one
/// step, finite values, depth strictly increasing, force ≥ 0 and never
/// below 99 % of its running maximum (a monotone curve up to solver noise),
/// and the stated stop criterion reached (`force_target`: the last force
/// ≥ the target; `depth_limit`: the last depth ≥ the limit, both to 1e-6
/// relative). Any other stop reason is rejected.
pub fn verify_result(result: &CachedResult, control: &Control) -> Result<(), String> {
    let s = &result.steps;
    let Some(last) = s.last() else {
        return Err("no converged step".into());
    };
    let mut fmax: f64 = 0.0;
    let mut dprev = 0.0;
    for (i, st) in s.iter().enumerate() {
        let k = i + 1;
        if !(st.depth_m.is_finite() && st.force_n.is_finite() && st.area_m2.is_finite()) {
            return Err(format!("step {k} holds a non-finite value"));
        }
        if st.depth_m <= dprev {
            return Err(format!(
                "step {k}: depth {:.4} µm does not increase (previous {:.4} µm)",
                st.depth_m * 1e6,
                dprev * 1e6
            ));
        }
        if st.force_n < 0.0 || st.force_n < 0.99 * fmax {
            return Err(format!(
                "step {k}: force {:.3} N falls below the earlier {:.3} N (curve not monotone)",
                st.force_n, fmax
            ));
        }
        dprev = st.depth_m;
        fmax = fmax.max(st.force_n);
    }
    let tol = 1e-6;
    match result.stop_reason.as_str() {
        "force_target" if last.force_n >= control.force_target_n * (1.0 - tol) => Ok(()),
        "force_target" => Err(format!(
            "stop reason force_target, but the last force {:.3} N is below the target {} N",
            last.force_n, control.force_target_n
        )),
        "depth_limit" if last.depth_m >= control.depth_max_m * (1.0 - tol) => Ok(()),
        "depth_limit" => Err(format!(
            "stop reason depth_limit, but the last depth {:.4} µm is short of the limit {:.4} µm",
            last.depth_m * 1e6,
            control.depth_max_m * 1e6
        )),
        other => Err(format!(
            "stop reason {other:?} is none of force_target, depth_limit"
        )),
    }
}

/// State of one cache entry as [`verify_cache`] found it.
#[derive(Debug, Clone, PartialEq)]
pub enum EntryState {
    /// Complete and verified.
    Good,
    /// No complete entry.
    Missing,
    /// An entry is there but fails a check; `reason` says which.
    Bad {
        /// What is wrong.
        reason: String,
    },
}

/// Re-checks the cache entry of every job of `manifest`: status and result
/// files parse and agree on the hash, the format tag, solver and version
/// match the manifest, the steps pass [`verify_result`] against the job's
/// control, and the cached `steps.csv` (if there) holds the same steps.
pub fn verify_cache(manifest: &Manifest, results_dir: &Path) -> Vec<(String, EntryState)> {
    manifest
        .jobs
        .iter()
        .map(|j| (j.id.clone(), verify_entry(manifest, j, results_dir)))
        .collect()
}

fn verify_entry(manifest: &Manifest, job: &ManifestJob, results_dir: &Path) -> EntryState {
    let dir = cache_dir(results_dir, &job.hash);
    let bad = |reason: String| EntryState::Bad { reason };
    let sp = dir.join("status.json");
    if !dir.exists() {
        recover_replaced(results_dir, &job.hash);
    }
    let Ok(st_text) = std::fs::read_to_string(&sp) else {
        return if dir.exists() {
            bad(format!("{} is missing (an unfinished entry)", sp.display()))
        } else {
            EntryState::Missing
        };
    };
    let status: CacheStatus = match serde_json::from_str(&st_text) {
        Ok(s) => s,
        Err(e) => return bad(format!("{}: {e}", sp.display())),
    };
    if status.status != "complete" || status.hash != job.hash {
        return bad(format!(
            "{}: status {:?} for hash {}",
            sp.display(),
            status.status,
            status.hash
        ));
    }
    let rp = dir.join("result.json");
    let r: CachedResult = match std::fs::read_to_string(&rp)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(r) => r,
        Err(e) => return bad(format!("{}: {e}", rp.display())),
    };
    if r.format != RESULT_FORMAT || r.hash != job.hash {
        return bad(format!(
            "{}: format {:?}, hash {} (expected {RESULT_FORMAT}, {})",
            rp.display(),
            r.format,
            r.hash,
            job.hash
        ));
    }
    if r.solver != manifest.solver || r.solver_version != manifest.solver_version {
        return bad(format!(
            "{}: solved by {} {:?}, the manifest names {} {:?}",
            rp.display(),
            r.solver,
            r.solver_version,
            manifest.solver,
            manifest.solver_version
        ));
    }
    if let Err(e) = verify_result(&r, &job.control) {
        return bad(format!("{}: {e}", rp.display()));
    }
    let csv = dir.join("steps.csv");
    if csv.exists() {
        match crate::fe::backend::parse_steps_csv(&csv) {
            Ok(steps) => {
                let same = steps.len() == r.steps.len()
                    && steps.iter().zip(&r.steps).all(|(a, b)| {
                        let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(y.abs());
                        close(a.depth_m, b.depth_m) && close(a.force_n, b.force_n)
                    });
                if !same {
                    return bad(format!(
                        "{} ({} steps) disagrees with result.json ({} steps)",
                        csv.display(),
                        steps.len(),
                        r.steps.len()
                    ));
                }
            }
            Err(e) => return bad(e.to_string()),
        }
    }
    EntryState::Good
}

/// Removes the cache entry of `hash` (for `--repair` of a bad one).
pub fn remove_cached(results_dir: &Path, hash: &str) -> Result<(), FeError> {
    let dir = cache_dir(results_dir, hash);
    match std::fs::remove_dir_all(&dir) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(FeError::io("cannot remove", &dir, e)),
    }
}

/// Settings of [`run_manifest`].
#[derive(Debug, Clone)]
pub struct BatchOptions {
    /// Parallelism, time limit, progress display.
    pub runner: RunnerOptions,
    /// Recompute jobs even if their result is cached.
    pub force: bool,
    /// Results folder (holds `cache/`).
    pub results_dir: PathBuf,
}

/// What [`run_manifest`] did.
#[derive(Debug, Clone, Default)]
pub struct BatchSummary {
    /// Jobs skipped because a complete cached result exists.
    pub cached: Vec<String>,
    /// Jobs not run because another job of the batch has the same hash.
    pub duplicates: Vec<String>,
    /// One report per job that ran.
    pub reports: Vec<JobReport>,
}

impl BatchSummary {
    /// Ids of the jobs that ran and did not succeed.
    pub fn failed(&self) -> Vec<&str> {
        self.reports
            .iter()
            .filter(|r| r.outcome != JobOutcome::Succeeded)
            .map(|r| r.id.as_str())
            .collect()
    }
}

/// Name of the lock file that keeps two batches off the same job folders.
pub const LOCK_FILE: &str = ".fe-run.lock";

/// Whether process `pid` exists (signal 0).
pub fn process_alive(pid: i32) -> bool {
    // SAFETY: kill(2) with signal 0 only checks for existence.
    pid > 0
        && (unsafe { libc::kill(pid, 0) } == 0
            || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM))
}

/// An exclusive `flock(2)` on `<manifest folder>/.fe-run.lock`, released
/// when dropped (or when the process dies, however it dies). The file
/// names its holder (`pid N`) and is removed on a clean end, so a file
/// left behind by a dead process is a stale lock: it is reported, then
/// taken over.
pub struct BatchLock {
    file: std::fs::File,
    path: PathBuf,
    /// The pid of a dead earlier holder whose lock file was found, if any.
    pub stale_pid: Option<i32>,
}

impl BatchLock {
    /// Takes the lock of the manifest folder `dir`, or says who holds it.
    pub fn acquire(dir: &Path) -> Result<Self, FeError> {
        use std::os::fd::AsRawFd;
        use std::os::unix::fs::MetadataExt;
        let path = dir.join(LOCK_FILE);
        loop {
            let mut file = std::fs::OpenOptions::new()
                .create(true)
                .truncate(false)
                .read(true)
                .write(true)
                .open(&path)
                .map_err(|e| FeError::io("cannot open lock file", &path, e))?;
            // SAFETY: flock(2) on a descriptor owned by `file`.
            let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
            if rc != 0 {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                return Err(FeError::Busy {
                    path,
                    holder: holder.trim().to_owned(),
                });
            }
            // The holder before us may have removed the file between our
            // open and flock: then we locked an orphan inode; retry.
            let same = match (file.metadata(), std::fs::metadata(&path)) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if !same {
                continue;
            }
            let mut text = String::new();
            let _ = std::io::Read::read_to_string(&mut file, &mut text);
            let stale_pid = text
                .trim()
                .strip_prefix("pid ")
                .and_then(|p| p.split_whitespace().next())
                .and_then(|p| p.parse::<i32>().ok())
                .filter(|&p| p != std::process::id() as i32);
            file.set_len(0)
                .and_then(|_| {
                    use std::io::Seek;
                    file.seek(std::io::SeekFrom::Start(0))?;
                    write!(file, "pid {}", std::process::id())
                })
                .map_err(|e| FeError::io("cannot write lock file", &path, e))?;
            return Ok(BatchLock {
                file,
                path,
                stale_pid,
            });
        }
    }
}

impl Drop for BatchLock {
    fn drop(&mut self) {
        // Removed while still locked, so no other batch holds it meanwhile.
        let _ = std::fs::remove_file(&self.path);
        let _ = &self.file;
    }
}

/// Where a job attempt's files and commands come from and how its outputs
/// are read: the solver backend for `fe-run` ([`BackendSource`]).
pub trait JobSource: Sync {
    /// Writes everything one attempt of `job` needs into the fresh, empty
    /// `attempt_dir` (inputs from `job_dir`) and returns its commands.
    fn stage(
        &self,
        job: &ManifestJob,
        job_dir: &Path,
        attempt_dir: &Path,
    ) -> Result<Vec<JobCommand>, String>;

    /// Turns the finished attempt's outputs in `attempt_dir` into its
    /// result, or says why there is none.
    fn read(
        &self,
        job: &ManifestJob,
        attempt_dir: &Path,
        how: &CommandsEnded,
    ) -> Result<CachedResult, String>;
}

/// Writes the job's full input into `<job dir>/job-input.json` (what
/// [`BackendSource`] renders each attempt from).
pub fn write_job_input(dir: &Path, input: &JobInput) -> Result<(), FeError> {
    let p = dir.join(JOB_INPUT_FILE);
    crate::util::atomic_write_json(&p, input).map_err(|e| FeError::io("cannot write", &p, e))
}

/// The jobs of a manifest run by its solver backend: each attempt's deck
/// and commands come from the backend, rendered from the job folder's
/// `job-input.json`, whose content hash must equal the manifest's.
pub struct BackendSource<'a> {
    /// The backend the manifest names.
    pub backend: &'a (dyn Backend + Sync),
    /// The manifest (solver version, for the hash and the result).
    pub manifest: &'a Manifest,
}

impl JobSource for BackendSource<'_> {
    fn stage(
        &self,
        job: &ManifestJob,
        job_dir: &Path,
        attempt_dir: &Path,
    ) -> Result<Vec<JobCommand>, String> {
        let p = job_dir.join(JOB_INPUT_FILE);
        let input: JobInput = std::fs::read_to_string(&p)
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
            .map_err(|e| {
                format!(
                    "cannot read the job input {} ({e}); run `tribo fe-prepare` again",
                    p.display()
                )
            })?;
        let hash = crate::fe::manifest::job_hash(&crate::fe::manifest::JobHashInput::new(
            &input,
            self.backend.name(),
            &self.manifest.solver_version,
            &self.backend.templates_for(input.control.kinematics),
        ));
        if hash != job.hash {
            return Err(format!(
                "{} hashes to {hash}, the manifest says {} (edited job or other tribo version): run `tribo fe-prepare` again",
                p.display(),
                job.hash
            ));
        }
        let cmds = self
            .backend
            .write_job(&input, attempt_dir)
            .map_err(|e| e.to_string())?;
        Ok(cmds
            .iter()
            .map(|c| JobCommand::from_command(c, attempt_dir))
            .collect())
    }

    fn read(
        &self,
        job: &ManifestJob,
        attempt_dir: &Path,
        how: &CommandsEnded,
    ) -> Result<CachedResult, String> {
        cached_result_of(
            self.backend,
            self.manifest,
            &job.id,
            &job.hash,
            attempt_dir,
            how,
        )
    }
}

/// Runs every job of `manifest` that has no complete cached result (all of
/// them with `opts.force`). Each attempt runs in a fresh
/// `<job dir>/attempt/` staged by `source` (which also gives the
/// commands); every program is checked to exist before the first starts.
/// Jobs with equal hashes run once. Only one batch at a time may run the
/// jobs of one manifest folder ([`LOCK_FILE`]).
/// A result is accepted only if every command exited 0, `source.read`
/// accepts the outputs and [`verify_result`] passes; it is then stored in
/// the cache at once ([`store_cached_checked`]), so a batch killed later
/// loses nothing. After SIGINT/SIGTERM (see [`install_interrupt_handler`])
/// it returns [`FeError::Interrupted`].
pub fn run_manifest<S: JobSource + ?Sized>(
    manifest: &Manifest,
    manifest_path: &Path,
    opts: &BatchOptions,
    source: &S,
) -> Result<BatchSummary, FeError> {
    let base = Manifest::base_dir(manifest_path);
    let lock = BatchLock::acquire(&base)?;
    if let Some(pid) = lock.stale_pid {
        if !process_alive(pid) {
            eprintln!(
                "note: a stale lock of process {pid} (no longer running) was left in {}; that batch ended abnormally, its unfinished jobs run again",
                base.join(LOCK_FILE).display()
            );
        }
    }
    run_selected(manifest, manifest_path, opts, source, None)
}

/// Runs the one job `job_id` of `manifest` like [`run_manifest`] (one
/// task of a cluster job array): waits for the job's own lock
/// (`<job dir>/.task.lock`, so a duplicate task waits and then finds the
/// result cached) instead of the manifest's batch lock.
pub fn run_one_job<S: JobSource + ?Sized>(
    manifest: &Manifest,
    manifest_path: &Path,
    job_id: &str,
    opts: &BatchOptions,
    source: &S,
) -> Result<BatchSummary, FeError> {
    use std::os::fd::AsRawFd;
    let job = manifest
        .jobs
        .iter()
        .find(|j| j.id == job_id)
        .ok_or_else(|| FeError::BadJobResult {
            job: job_id.into(),
            reason: format!("no such job in {}", manifest_path.display()),
        })?;
    let dir = Manifest::base_dir(manifest_path).join(&job.dir);
    std::fs::create_dir_all(&dir).map_err(|e| FeError::io("cannot create", &dir, e))?;
    let lp = dir.join(".task.lock");
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lp)
        .map_err(|e| FeError::io("cannot open lock file", &lp, e))?;
    // SAFETY: flock(2) on a descriptor owned by `file` (blocking).
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX) } != 0 {
        return Err(FeError::io(
            "cannot lock",
            &lp,
            std::io::Error::last_os_error(),
        ));
    }
    let r = run_selected(manifest, manifest_path, opts, source, Some(job_id));
    drop(file);
    r
}

fn run_selected<S: JobSource + ?Sized>(
    manifest: &Manifest,
    manifest_path: &Path,
    opts: &BatchOptions,
    source: &S,
    only: Option<&str>,
) -> Result<BatchSummary, FeError> {
    let base = Manifest::base_dir(manifest_path);
    let mut summary = BatchSummary::default();
    let mut todo = Vec::new();
    let mut hashes = std::collections::BTreeSet::new();
    for mj in manifest
        .jobs
        .iter()
        .filter(|j| only.is_none_or(|id| j.id == id))
    {
        if !opts.force && load_cached(&opts.results_dir, &mj.hash).is_some() {
            summary.cached.push(mj.id.clone());
        } else if hashes.insert(mj.hash.as_str()) {
            todo.push(mj);
        } else {
            // Same content as a job already queued (a symmetric particle):
            // its result serves both.
            summary.duplicates.push(mj.id.clone());
        }
    }
    if todo.is_empty() {
        return Ok(summary);
    }
    let mut runner = Vec::with_capacity(todo.len());
    for mj in &todo {
        let job_dir = base.join(&mj.dir);
        let attempt = job_dir.join(ATTEMPT_DIR);
        if attempt.exists() {
            std::fs::remove_dir_all(&attempt)
                .map_err(|e| FeError::io("cannot clear the attempt folder", &attempt, e))?;
        }
        std::fs::create_dir_all(&attempt)
            .map_err(|e| FeError::io("cannot create the attempt folder", &attempt, e))?;
        let commands =
            source
                .stage(mj, &job_dir, &attempt)
                .map_err(|reason| FeError::BadJobResult {
                    job: mj.id.clone(),
                    reason,
                })?;
        runner.push(RunnerJob {
            id: mj.id.clone(),
            dir: attempt,
            commands,
            depth_max_m: mj.control.depth_max_m,
            force_target_n: mj.control.force_target_n,
        });
    }
    check_programs(&runner)?;
    let by_id: BTreeMap<&str, &ManifestJob> =
        manifest.jobs.iter().map(|j| (j.id.as_str(), j)).collect();
    summary.reports = run_jobs(&runner, &opts.runner, |rj, how, wall_s| {
        let mj = by_id[rj.id.as_str()];
        let job = AcceptJob {
            id: &rj.id,
            hash: &mj.hash,
            control: &mj.control,
        };
        let csv = rj.dir.join(&opts.runner.progress_file);
        accept_result(&opts.results_dir, &job, how, wall_s, &csv, &|| {
            source.read(mj, &rj.dir, how)
        })
    });
    if interrupted() {
        let done = summary
            .reports
            .iter()
            .filter(|r| r.outcome == JobOutcome::Succeeded)
            .count();
        return Err(FeError::Interrupted { done });
    }
    Ok(summary)
}

/// Cached results (job id → result) of every job of `manifest` that has one.
pub fn collect_cached(manifest: &Manifest, results_dir: &Path) -> BTreeMap<String, CachedResult> {
    manifest
        .jobs
        .iter()
        .filter_map(|j| load_cached(results_dir, &j.hash).map(|r| (j.id.clone(), r)))
        .collect()
}

/// The solver backend called `name` (`freefem`; `dolfinx` once its
/// backend is part of the build).
pub fn backend_by_name(name: &str) -> Result<Box<dyn Backend + Sync>, FeError> {
    match name {
        "freefem" => Ok(Box::new(crate::fe::backend::freefem::FreeFem::default())),
        "dolfinx" => Ok(Box::new(crate::fe::backend::dolfinx::Dolfinx::default())),
        _ => Err(FeError::UnknownSolver {
            name: name.into(),
            available: "freefem, dolfinx".into(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_parses_the_backend_csv_in_mm_and_si_csv() {
        let t =
            "step,d_mm,F_N,area_mm2,newton_its,cutbacks\n1,0.01,12.5,0.1,5,0\n2,0.02,40,0.2,6,0\n";
        let (n, d, f) = progress_from_csv(t).unwrap();
        assert_eq!(n, 2);
        assert!((d - 2e-5).abs() < 1e-15 && f == 40.0);
        let t = "depth_m,force_n\n0.001,3\n";
        assert_eq!(progress_from_csv(t), Some((1, 0.001, 3.0)));
        assert_eq!(progress_from_csv("step,d_mm,F_N\n"), None);
        assert_eq!(progress_from_csv("a,b\n1,2\n"), None);
    }

    #[test]
    fn install_hints_name_the_debian_packages() {
        assert!(install_hint("gmsh").ends_with("gmsh"));
        assert!(install_hint("/usr/bin/FreeFem++").contains("freefem++ libfreefem++"));
        assert!(install_hint("python3").contains("python3-dolfinx"));
    }

    fn result(hash: &str, forces: &[f64], stop: &str) -> CachedResult {
        CachedResult {
            format: RESULT_FORMAT.into(),
            job_id: "t00-cu".into(),
            hash: hash.into(),
            solver: "freefem".into(),
            solver_version: "4.11".into(),
            steps: forces
                .iter()
                .enumerate()
                .map(|(i, &f)| StepRecord {
                    depth_m: (i + 1) as f64 * 1e-6,
                    force_n: f,
                    area_m2: 1e-10,
                    newton_its: 3,
                    cutbacks: 0,
                })
                .collect(),
            stop_reason: stop.into(),
            dofs: 10,
            solver_wall_s: 1.0,
            solver_cpu_s: 1.0,
            runner_wall_s: 0.0,
            timings: serde_json::Value::Null,
        }
    }

    /// Only a result of a clean run, with the job's hash and steps that pass
    /// `verify_result`, enters the cache; every rejection names its reason.
    #[test]
    fn accept_result_stores_verified_results_only() {
        let dir = tempfile::tempdir().unwrap();
        let results = dir.path();
        let control = Control {
            force_target_n: 10.0,
            depth_max_m: 1e-3,
            n_steps: 10,
            penalty_factor: 10.0,
            newton_rtol: 1e-8,
            max_newton_its: 20,
            max_cutbacks: 4,
            kinematics: crate::fe::job::Kinematics::Small,
            first_step_m: 0.0,
            max_step_per_depth: 0.0,
            mesh_bands: 0,
        };
        let job = AcceptJob {
            id: "t00-cu",
            hash: "abc",
            control: &control,
        };
        let csv = dir.path().join("no-steps.csv");
        let ok = CommandsEnded::AllSucceeded;
        let failed = CommandsEnded::Failed {
            command: "FreeFem++ deck.edp".into(),
            status: "exit status: 1".into(),
        };
        let good = || Ok(result("abc", &[1.0, 5.0, 10.0], "force_target"));
        // A failed command is no result, even when the folder reads fine.
        let e = accept_result(results, &job, &failed, 2.0, &csv, &good).unwrap_err();
        assert!(e.contains("`FreeFem++ deck.edp` exited"), "{e}");
        // Force falling on the way: rejected by verify_result.
        let bad = || Ok(result("abc", &[1.0, 5.0, 3.0, 10.0], "force_target"));
        let e = accept_result(results, &job, &ok, 2.0, &csv, &bad).unwrap_err();
        assert!(
            e.contains("result rejected") && e.contains("not monotone"),
            "{e}"
        );
        // Stop criterion claimed but not reached.
        let short = || Ok(result("abc", &[1.0, 5.0], "force_target"));
        let e = accept_result(results, &job, &ok, 2.0, &csv, &short).unwrap_err();
        assert!(e.contains("below the target"), "{e}");
        // Another job's result.
        let other = || Ok(result("xyz", &[1.0, 5.0, 10.0], "force_target"));
        let e = accept_result(results, &job, &ok, 2.0, &csv, &other).unwrap_err();
        assert!(e.contains("does not match the job hash abc"), "{e}");
        assert!(load_cached(results, "abc").is_none(), "nothing was cached");
        accept_result(results, &job, &ok, 2.0, &csv, &good).unwrap();
        let r = load_cached(results, "abc").unwrap();
        assert_eq!((r.steps.len(), r.runner_wall_s), (3, 2.0));
    }
}
