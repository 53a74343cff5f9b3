//! `tribo fe-run`: run the jobs of a manifest (cached results are reused),
//! then post-process all results into a curve library (Eq. 1).

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tribo::fe::manifest::folder_name;
use tribo::fe::manifest::{Manifest, MANIFEST_FILE};
use tribo::fe::post::{build_library, GridTop, PostOptions};
use tribo::fe::run::backend_by_name;
use tribo::fe::run::{
    collect_cached, run_manifest, time_limit_from_s, verify_cache, BackendSource, BatchOptions,
    CachedResult, EntryState, JobOutcome, RunnerOptions,
};

/// Where the library's force grid ends.
#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum GridTopArg {
    /// At the smallest final force of all jobs (nothing extrapolated).
    Common,
    /// At the largest final force (shorter curves extended, marked in provenance).
    Max,
}

/// Run FE jobs headless, N at a time, and build the curve library.
#[derive(Args, Debug)]
pub struct FeRunArgs {
    /// Manifest written by fe-prepare (default: the newest
    /// ./solver_decks/*/*/manifest.json).
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// Jobs running at the same time (one per core is fastest).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Wall-time limit of one job, s (its process group is killed).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub time_limit: Option<f64>,
    /// Recompute jobs that have a cached result.
    #[arg(long)]
    pub force: bool,
    /// Build the library from the complete orientation pairs even if some jobs have no result.
    #[arg(long)]
    pub partial: bool,
    /// Results folder (default: the manifest's, i.e. <out>/results).
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Where the common force grid ends.
    #[arg(long, value_enum, default_value = "common")]
    pub grid_top: GridTopArg,
    /// Log-spaced force grid points after 0 N.
    #[arg(long, default_value_t = 64)]
    pub grid_points: usize,
    /// Library file to write (default:
    /// <results>/<particle>/<accuracy>-<solver>/library.json).
    #[arg(long)]
    pub library: Option<PathBuf>,
    /// Only run the jobs; do not build the library.
    #[arg(long)]
    pub no_post: bool,
    /// No progress bars (job ends are still printed).
    #[arg(long)]
    pub no_progress: bool,
    /// Re-check every cache entry of the manifest and report; run nothing.
    #[arg(long, conflicts_with = "repair")]
    pub verify: bool,
    /// Like --verify, then remove the bad entries and run those jobs (and
    /// any missing ones) again.
    #[arg(long)]
    pub repair: bool,
    /// The executor and its SLURM settings.
    #[command(flatten)]
    pub exec: super::ExecutorArgs,
}

/// Arguments of the hidden `tribo fe-run-task` (one array task).
#[derive(Args, Debug)]
pub struct FeRunTaskArgs {
    /// The manifest.
    #[arg(long)]
    pub manifest: PathBuf,
    /// Results folder (holds cache/).
    #[arg(long)]
    pub results: PathBuf,
    /// Task list of the batch (line i = job id of task i).
    #[arg(long)]
    pub tasks: PathBuf,
    /// This task's index.
    #[arg(long)]
    pub task: usize,
    /// Wall-time limit of the job, s.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub time_limit: Option<f64>,
}

/// Runs one job of a manifest as a cluster array task, with the local
/// executor's rules (fresh attempt folder, verified result, cache).
pub fn run_task(args: FeRunTaskArgs) -> anyhow::Result<()> {
    let manifest = Manifest::load(&args.manifest)?;
    let id = tribo::fe::slurm::task_job_id(&args.tasks, args.task)?;
    let backend = backend_by_name(&manifest.solver)?;
    let v = backend.version()?;
    if v != manifest.solver_version {
        bail!(
            "task {}: the solver on this node is {v:?} but the jobs were prepared with {:?}: load the same solver version on the nodes (docs/cluster.md)",
            args.task,
            manifest.solver_version
        );
    }
    let time_limit = match args.time_limit {
        Some(t) => Some(time_limit_from_s(t).map_err(anyhow::Error::msg)?),
        None => None,
    };
    let opts = BatchOptions {
        runner: RunnerOptions {
            parallel: 1,
            time_limit,
            progress_file: tribo::fe::backend::STEPS_FILE.into(),
            show_progress: false,
            poll: Duration::from_millis(500),
        },
        force: false,
        results_dir: args.results.clone(),
    };
    let source = BackendSource {
        backend: backend.as_ref(),
        manifest: &manifest,
    };
    tribo::fe::run::install_interrupt_handler();
    let s = tribo::fe::run::run_one_job(&manifest, &args.manifest, &id, &opts, &source)?;
    if !s.failed().is_empty() {
        bail!("task {} (job {id}) failed", args.task);
    }
    println!("task {} (job {id}): result in the cache", args.task);
    Ok(())
}

/// Prints the cache check of every job; returns the ids of bad entries.
fn report_verify(manifest: &Manifest, results_dir: &Path) -> (Vec<(String, String)>, usize) {
    let states = verify_cache(manifest, results_dir);
    let mut bad = Vec::new();
    let (mut good, mut missing) = (0, 0);
    for (id, st) in &states {
        match st {
            EntryState::Good => good += 1,
            EntryState::Missing => missing += 1,
            EntryState::Bad { reason } => {
                println!("  BAD {id}: {reason}");
                bad.push((id.clone(), reason.clone()));
            }
        }
    }
    println!(
        "cache {}: {good} good, {} bad, {missing} missing of {} jobs",
        results_dir.join("cache").display(),
        bad.len(),
        states.len()
    );
    (bad, missing)
}

/// The newest `solver_decks/*/*/manifest.json` under the current folder.
fn newest_manifest() -> anyhow::Result<PathBuf> {
    let mut found: Vec<(std::time::SystemTime, PathBuf)> = Vec::new();
    let root = Path::new("solver_decks");
    for p in std::fs::read_dir(root)
        .with_context(|| {
            "no --manifest given and no ./solver_decks folder: run `tribo fe-prepare` first"
        })?
        .flatten()
    {
        let Ok(sub) = std::fs::read_dir(p.path()) else {
            continue;
        };
        for q in sub.flatten() {
            let m = q.path().join(MANIFEST_FILE);
            if let Ok(t) = std::fs::metadata(&m).and_then(|md| md.modified()) {
                found.push((t, m));
            }
        }
    }
    found.sort();
    match found.pop() {
        Some((_, m)) => {
            if !found.is_empty() {
                eprintln!(
                    "using the newest of {} manifests: {} (pass --manifest to choose)",
                    found.len() + 1,
                    m.display()
                );
            }
            Ok(m)
        }
        None => bail!("no manifest under ./solver_decks/*/*/: run `tribo fe-prepare` first or pass --manifest"),
    }
}

/// `path` with `.` and `a/..` removed lexically (for readable messages).
fn normalize(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out: Vec<Component> = Vec::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    if out.is_empty() {
        PathBuf::from(".")
    } else {
        out.iter().collect()
    }
}

/// Runs `tribo fe-run`.
pub fn run(args: FeRunArgs) -> anyhow::Result<()> {
    tribo::ranges::GRID_POINTS.check_count_as("--grid-points", args.grid_points)?;
    let mpath = match &args.manifest {
        Some(p) => p.clone(),
        None => newest_manifest()?,
    };
    let manifest = Manifest::load(&mpath)?;
    if args.exec.is_slurm() && !(args.verify || args.repair) {
        tribo::fe::slurm::check_slurm()?;
    }
    let base = Manifest::base_dir(&mpath);
    let results_dir = normalize(
        &args
            .results
            .clone()
            .unwrap_or_else(|| base.join(&manifest.results_dir)),
    );
    if args.jobs == 0 {
        bail!("--jobs 0: at least one job must run at a time (allowed: 1 or more)");
    }
    if args.grid_points == 0 {
        bail!("--grid-points 0: the force grid needs at least 1 point after 0 N");
    }
    let time_limit = match args.time_limit {
        Some(t) => Some(time_limit_from_s(t).map_err(anyhow::Error::msg)?),
        None => None,
    };
    if args.verify || args.repair {
        let (bad, _) = report_verify(&manifest, &results_dir);
        if args.verify {
            if !bad.is_empty() {
                bail!(
                    "{} cache entries are bad; `tribo fe-run --repair --manifest {}` runs them again",
                    bad.len(),
                    mpath.display()
                );
            }
            return Ok(());
        }
        for (id, _) in &bad {
            let job = manifest
                .jobs
                .iter()
                .find(|j| &j.id == id)
                .expect("job of the manifest");
            tribo::fe::run::remove_cached(&results_dir, &job.hash)?;
        }
        if !bad.is_empty() {
            println!("removed {} bad entries; running them again", bad.len());
        }
    }
    let backend = backend_by_name(&manifest.solver)?;
    println!(
        "manifest {}: {} jobs of particle {}, {} accuracy, {}",
        mpath.display(),
        manifest.jobs.len(),
        manifest.particle_name,
        manifest.accuracy,
        manifest.solver
    );
    let opts = BatchOptions {
        runner: RunnerOptions {
            parallel: args.jobs,
            time_limit,
            progress_file: tribo::fe::backend::STEPS_FILE.into(),
            show_progress: !args.no_progress,
            poll: Duration::from_millis(500),
        },
        force: args.force,
        results_dir: results_dir.clone(),
    };
    let todo = manifest.jobs.len()
        - if args.force {
            0
        } else {
            collect_cached(&manifest, &results_dir).len()
        };
    if todo > 0 {
        // The hashes hold the solver version of fe-prepare: a changed solver needs a new prepare.
        let v = backend.version()?;
        if v != manifest.solver_version {
            bail!(
                "the solver is now {v:?} but the jobs were prepared with {:?}: run `tribo fe-prepare` again",
                manifest.solver_version
            );
        }
    }
    let source = BackendSource {
        backend: backend.as_ref(),
        manifest: &manifest,
    };
    let t0 = std::time::Instant::now();
    tribo::fe::run::install_interrupt_handler();
    if args.exec.is_slurm() {
        return run_slurm(&args, &manifest, &mpath, &results_dir, time_limit, t0);
    }
    let summary = match run_manifest(&manifest, &mpath, &opts, &source) {
        Err(e @ tribo::fe::error::FeError::Interrupted { .. }) => {
            eprintln!("{e}");
            std::process::exit(130);
        }
        r => r?,
    };
    let failed: Vec<&str> = summary.failed();
    let n_ok = summary
        .reports
        .iter()
        .filter(|r| r.outcome == JobOutcome::Succeeded)
        .count();
    println!(
        "{} cached, {} ran ({} succeeded, {} failed) in {:.1} s{}",
        summary.cached.len(),
        summary.reports.len(),
        n_ok,
        failed.len(),
        t0.elapsed().as_secs_f64(),
        if summary.duplicates.is_empty() {
            String::new()
        } else {
            format!(
                "; {} more jobs share the hash of one that ran",
                summary.duplicates.len()
            )
        }
    );
    if !failed.is_empty() {
        eprintln!(
            "failed jobs: {} (logs: <job dir>/attempt/run.log under {})",
            failed.join(", "),
            base.display()
        );
    }
    if args.no_post {
        if !failed.is_empty() {
            bail!("{} jobs failed", failed.len());
        }
        return Ok(());
    }
    build_and_save(&args, &manifest, &mpath, &results_dir)?;
    if !failed.is_empty() {
        bail!(
            "{} jobs failed; the library was built with --partial from the complete orientation pairs",
            failed.len()
        );
    }
    Ok(())
}

/// `fe-run --executor slurm`: the pending jobs as one job array, followed
/// until done; then the library as with the local executor.
fn run_slurm(
    args: &FeRunArgs,
    manifest: &Manifest,
    mpath: &Path,
    results_dir: &Path,
    time_limit: Option<Duration>,
    t0: std::time::Instant,
) -> anyhow::Result<()> {
    if args.force {
        bail!("--force is not available with --executor slurm (remove the cache entries, or use --repair for bad ones)");
    }
    let opts = args.exec.slurm_options(
        tribo::fe::slurm::default_time(&manifest.accuracy, manifest.kinematics),
        tribo::fe::slurm::default_mem_mb(&manifest.accuracy, manifest.kinematics),
        !args.no_progress,
    )?;
    let summary = tribo::fe::slurm::run_on_slurm(
        manifest,
        mpath,
        results_dir,
        &opts,
        &std::env::current_exe().context("cannot find the tribo executable")?,
        time_limit.map(|d| d.as_secs_f64()),
        &tribo::fe::run::interrupted,
    )?;
    let Some(s) = summary else {
        eprintln!(
            "interrupted; the SLURM tasks keep running; rerun the same command to follow them and build the library"
        );
        std::process::exit(130);
    };
    println!(
        "{} cached, {} in {:.1} s; arrays {}",
        s.cached,
        s.ran_text(),
        t0.elapsed().as_secs_f64(),
        s.arrays_text()
    );
    if args.no_post {
        if !s.failed.is_empty() {
            bail!("{} SLURM tasks failed", s.failed.len());
        }
        return Ok(());
    }
    build_and_save(args, manifest, mpath, results_dir)?;
    if !s.failed.is_empty() {
        let ids: Vec<&str> = s.failed.iter().map(|f| f.0.as_str()).collect();
        bail!(
            "{} SLURM tasks failed after {} submissions each: {}",
            ids.len(),
            args.exec.max_submits,
            ids.join(", ")
        );
    }
    Ok(())
}

/// Builds the curve library from the cached results and saves it.
fn build_and_save(
    args: &FeRunArgs,
    manifest: &Manifest,
    mpath: &Path,
    results_dir: &Path,
) -> anyhow::Result<()> {
    let results: BTreeMap<String, CachedResult> = collect_cached(manifest, results_dir);
    let post = PostOptions {
        n_log: args.grid_points,
        grid_top: match args.grid_top {
            GridTopArg::Common => GridTop::Common,
            GridTopArg::Max => GridTop::Max,
        },
        partial: args.partial,
    };
    let lib = build_library(manifest, mpath, &results, &post)?;
    let lib_path = args.library.clone().unwrap_or_else(|| {
        results_dir
            .join(folder_name(&manifest.particle_name))
            .join(match manifest.kinematics {
                tribo::fe::job::Kinematics::Small => {
                    format!("{}-{}", manifest.accuracy, manifest.solver)
                }
                tribo::fe::job::Kinematics::Finite => {
                    format!("{}-{}-finite", manifest.accuracy, manifest.solver)
                }
            })
            .join("library.json")
    });
    lib.save(&lib_path)
        .with_context(|| format!("cannot write {}", lib_path.display()))?;
    let n_ext = lib.provenance.details["extrapolated"]
        .as_array()
        .map(Vec::len)
        .unwrap_or(0);
    println!(
        "library: {} ({} orientations, force grid 0 … {:.1} N in {} points, {} extrapolated values, solver wall time {:.0} s)",
        lib_path.display(),
        lib.orientations.len(),
        lib.force_grid_n.last().copied().unwrap_or(0.0),
        lib.force_grid_n.len(),
        n_ext,
        lib.provenance.wall_time_s
    );
    Ok(())
}
