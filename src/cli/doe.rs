//! `tribo doe DESIGN [--jobs N] [--repeats K] --out DIR`: run a design of
//! experiments (the paper's one-factor-at-a-time design, `paper`, or a
//! folder / comma-separated list of scenes), each scene over K seeds, N
//! runs at a time here or one SLURM array task per run (`--executor
//! slurm`, docs/cluster.md), and write DIR/report.md with PNGs, doe.json
//! and doe.csv. Each run's own folder keeps its time series, summaries,
//! topography.json and PNGs; the depth-map data files (.npy/.vti) only
//! with `--depth-maps`.

use anyhow::Context;
use clap::Args;
use std::path::{Path, PathBuf};
use tribo::curves::eval::InterpolationMode;
use tribo::scene::design::{load_design, run_design, DoeOptions};
use tribo::scene::pipeline::RunOptions;
use tribo::scene::Effect;

/// Run a design of experiments and write its report.
#[derive(Args, Debug)]
pub struct DoeArgs {
    /// The design and how its runs are made.
    #[command(flatten)]
    pub design: DesignArgs,
    /// Runs at a time (threads; local executor).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Output folder (report.md, doe.json, doe.csv, PNGs, runs/).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace tribo's earlier results in the output folder (other files
    /// there are kept); without it a folder that holds anything is refused,
    /// except one holding a SLURM batch of the same design, which is continued.
    #[arg(long)]
    pub force: bool,
    /// Exit non-zero when any run raises a physical sanity flag (no
    /// contact, extrapolation beyond the library, footprint outside the
    /// sector; each run's summary.json → sanity, doe.json → sanity_flags).
    /// Without it the flags are warnings.
    #[arg(long)]
    pub strict: bool,
    /// The executor and its SLURM settings.
    #[command(flatten)]
    pub exec: super::ExecutorArgs,
    /// No progress bars (SLURM executor; task ends are still printed).
    #[arg(long)]
    pub no_progress: bool,
}

/// The design and the settings every run of it shares (the SLURM tasks
/// re-derive their scenes from exactly these).
#[derive(Args, Debug, Clone)]
pub struct DesignArgs {
    /// `paper` (docs/model.md §2.5, tests 1–13), a folder of scene files, or a
    /// comma-separated list of scene files.
    pub design: String,
    /// Seeds per scene (the scene's seed, seed + 1, …).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Override every scene's disc travel s, m (shorter = faster, noisier).
    #[arg(long, value_name = "M")]
    pub travel: Option<f64>,
    /// Override every scene's curve library (a path, `fe` or `analytic`).
    #[arg(long)]
    pub library: Option<String>,
    /// Override every scene's interpolation over orientation: `paper`
    /// (docs/model.md §1.4, what the paper's scenes use) or `exact_height` (§5.1).
    #[arg(long, value_parser = parse_interpolation)]
    pub interpolation: Option<InterpolationMode>,
    /// Leave out the per-run plots (the report's plots are always drawn).
    #[arg(long)]
    pub no_run_plots: bool,
    /// Keep every run's depth-map data files (runs/<scene>/seed-<k>/depth.npy
    /// and depth.vti, ~48 MB per run at the default 10 µm grid). Without it a
    /// run keeps only topography.json (maximum depth, processed area) and
    /// depth.png.
    #[arg(long)]
    pub depth_maps: bool,
    /// Project root for relative paths and the FE folders.
    #[arg(long, default_value = ".")]
    pub root: PathBuf,
}

/// Arguments of the hidden `tribo doe-run-task` (one SLURM array task).
#[derive(Args, Debug)]
pub struct DoeRunTaskArgs {
    /// The design, as the submitter had it (absolute paths).
    #[command(flatten)]
    pub design: DesignArgs,
    /// The DOE folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Task list of the batch (line i = run of task i).
    #[arg(long)]
    pub tasks: PathBuf,
    /// This task's index.
    #[arg(long)]
    pub task: usize,
}

fn parse_interpolation(s: &str) -> Result<InterpolationMode, String> {
    s.parse()
}

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

impl DesignArgs {
    /// The scenes of the design with every override applied.
    fn scenes(&self) -> anyhow::Result<Vec<tribo::scene::Scene>> {
        let mut scenes = load_design(&self.design)?;
        for s in &mut scenes {
            if let Some(t) = self.travel {
                s.operating.travel_m = t;
                if s.operating.settle_travel_m >= t {
                    s.operating.settle_travel_m = 0.0;
                }
            }
            if let Some(l) = &self.library {
                s.curves.library = Some(l.clone());
            }
            if let Some(m) = self.interpolation {
                s.curves.interpolation = Some(m);
            }
            if self.no_run_plots {
                s.effects.remove(Effect::Plots);
            }
            s.validate(&format!("design {} scene {}", self.design, s.name))?;
        }
        Ok(scenes)
    }

    fn run_options(&self) -> RunOptions {
        RunOptions {
            root: self.root.clone(),
            run_fe_with: None,
            fe_jobs: 2,
            command: std::env::args().collect::<Vec<_>>().join(" "),
            depth_map_files: self.depth_maps,
        }
    }

    /// The same design with absolute paths (for the tasks on the nodes).
    fn absolute(&self) -> DesignArgs {
        let design = if self.design == "paper" {
            self.design.clone()
        } else {
            self.design
                .split(',')
                .map(|p| absolute(Path::new(p)).display().to_string())
                .collect::<Vec<_>>()
                .join(",")
        };
        DesignArgs {
            design,
            root: absolute(&self.root),
            ..self.clone()
        }
    }

    /// The arguments that make `tribo doe-run-task` derive the same runs.
    fn task_args(&self) -> Vec<String> {
        let mut a = vec![
            self.design.clone(),
            "--repeats".into(),
            self.repeats.to_string(),
            "--root".into(),
            self.root.display().to_string(),
        ];
        if let Some(t) = self.travel {
            a.extend(["--travel".into(), format!("{t:?}")]);
        }
        if let Some(l) = &self.library {
            a.extend(["--library".into(), l.clone()]);
        }
        if let Some(m) = self.interpolation {
            a.extend(["--interpolation".into(), m.as_str().into()]);
        }
        if self.no_run_plots {
            a.push("--no-run-plots".into());
        }
        if self.depth_maps {
            a.push("--depth-maps".into());
        }
        a
    }
}

/// Runs `tribo doe-run-task`: one run of a design, its record in the batch folder.
pub fn run_task(args: DoeRunTaskArgs) -> anyhow::Result<()> {
    let scenes = args.design.scenes()?;
    let path = tribo::scene::design_slurm::run_design_task(
        &scenes,
        &args.out,
        args.design.repeats.max(1),
        &args.design.run_options(),
        &args.tasks,
        args.task,
    )?;
    println!("task {}: record {}", args.task, path.display());
    Ok(())
}

/// Runs `tribo doe`.
pub fn run(args: DoeArgs) -> anyhow::Result<()> {
    let slurm = args.exec.is_slurm();
    // The tasks on the nodes must find the same files from another folder.
    let design = if slurm {
        args.design.absolute()
    } else {
        args.design.clone()
    };
    let scenes = design.scenes()?;
    let repeats = design.repeats.max(1);
    let opts = DoeOptions {
        jobs: args.jobs.max(1),
        repeats,
        run: design.run_options(),
        title: format!(
            "Design of experiments: {} ({} scenes × {} seeds{})",
            args.design.design,
            scenes.len(),
            repeats,
            design
                .travel
                .map_or(String::new(), |s| format!(", travel s = {s} m"))
        ),
    };
    println!(
        "design {}: {} scenes × {} seeds, {} → {}",
        args.design.design,
        scenes.len(),
        opts.repeats,
        if slurm {
            "one SLURM task per run".to_owned()
        } else {
            format!("{} at a time", opts.jobs)
        },
        args.out.display()
    );
    let done = |scene: &str, seed: u64, r: Result<&tribo::report::doe::RunRecord, &str>| match r {
        Ok(rec) => println!(
            "  {scene} seed {seed}: mean F_N/F_g = {:.4}, mean h0 = {:.4} mm{}, {:.1} s",
            rec.mean_fn_over_fg,
            rec.h0_m.mean * 1e3,
            rec.max_depth_m
                .map_or(String::new(), |d| format!(", max depth {:.2} µm", d * 1e6)),
            rec.wall_time_s
        ),
        Err(e) => eprintln!("  {scene} seed {seed}: FAILED: {e}"),
    };
    let outcome = if slurm {
        match run_slurm(&args, &design, &scenes, &opts, &done)? {
            Some(o) => o,
            None => {
                eprintln!(
                    "interrupted; the SLURM tasks keep running; rerun the same command to follow them and write the report"
                );
                std::process::exit(130);
            }
        }
    } else {
        let out_dir = tribo::util::claim_out_dir(&args.out, args.force, "--out")?;
        let outcome = run_design(&scenes, &args.out, &opts, &done)?;
        out_dir.finish()?;
        outcome
    };
    println!(
        "{} runs, {} failed; wrote {}, {}, {} and {} PNGs",
        outcome.runs.len(),
        outcome.failures.len(),
        outcome.files.report_md.display(),
        outcome.files.doe_json.display(),
        outcome.files.doe_csv.display(),
        outcome.files.pngs.len()
    );
    let mut flagged = Vec::new();
    for rec in &outcome.runs {
        for m in &rec.sanity_flags {
            flagged.push(format!("{} seed {}: {m}", rec.scene, rec.seed));
        }
    }
    let sanity = super::report_sanity("design", &flagged, args.strict);
    if !outcome.failures.is_empty() {
        anyhow::bail!(
            "{} of {} runs failed (listed in the report)",
            outcome.failures.len(),
            outcome.failures.len() + outcome.runs.len()
        );
    }
    sanity
}

/// `doe --executor slurm`: one array task per run without a record,
/// followed to the end; `None` when interrupted.
fn run_slurm(
    args: &DoeArgs,
    design: &DesignArgs,
    scenes: &[tribo::scene::Scene],
    opts: &DoeOptions,
    done: &tribo::scene::design::OnDone<'_>,
) -> anyhow::Result<Option<tribo::scene::design::DoeOutcome>> {
    use tribo::scene::design_slurm as ds;
    let slurm = args.exec.slurm_options(
        ds::DEFAULT_TIME.into(),
        ds::DEFAULT_MEM_MB,
        !args.no_progress,
    )?;
    tribo::slurm::check_slurm()?;
    let key = ds::batch_key(scenes, opts);
    let out_dir = if !args.force && ds::is_resumable(&args.out, &key) {
        println!(
            "continuing the SLURM batch of this design in {}",
            args.out.join(ds::BATCH_DIR).display()
        );
        tribo::util::resume_out_dir(&args.out, "--out")?
    } else {
        let d = tribo::util::claim_out_dir(&args.out, args.force, "--out")?;
        std::fs::create_dir_all(args.out.join(ds::BATCH_DIR))
            .with_context(|| format!("cannot create {}", args.out.display()))?;
        // Recorded now, so that a later --force finds the batch folder even
        // if this call is interrupted.
        d.finish()?;
        d
    };
    let exe = std::env::current_exe().context("cannot find the tribo executable")?;
    let mut command = vec![exe.display().to_string(), "doe-run-task".into()];
    command.extend(design.task_args());
    command.extend(["--out".into(), absolute(&args.out).display().to_string()]);
    tribo::fe::run::install_interrupt_handler();
    let r = ds::run_design_on_slurm(
        scenes,
        &args.out,
        opts,
        &slurm,
        &command,
        &tribo::fe::run::interrupted,
        done,
    )?;
    let Some((outcome, s)) = r else {
        return Ok(None);
    };
    out_dir.finish()?;
    println!(
        "{} runs had a record, {}; arrays {}",
        s.cached,
        s.ran_text(),
        s.arrays_text()
    );
    Ok(Some(outcome))
}
