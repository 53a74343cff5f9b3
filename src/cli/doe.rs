//! `tribo doe DESIGN [--jobs N] [--repeats K] --out DIR`: run a design of
//! experiments (the paper's one-factor-at-a-time design, `paper`, or a
//! folder / comma-separated list of scenes), each scene over K seeds, N
//! runs at a time, and write DIR/report.md with PNGs, doe.json and doe.csv.
//! Each run's own folder keeps its time series, summaries, topography.json
//! and PNGs; the depth-map data files (.npy/.vti) only with `--depth-maps`.

use clap::Args;
use std::path::PathBuf;
use tribo::curves::eval::InterpolationMode;
use tribo::scene::design::{load_design, run_design, DoeOptions};
use tribo::scene::pipeline::RunOptions;
use tribo::scene::Effect;

/// Run a design of experiments and write its report.
#[derive(Args, Debug)]
pub struct DoeArgs {
    /// `paper` (docs/model.md §2.5, tests 1–13), a folder of scene files, or a
    /// comma-separated list of scene files.
    pub design: String,
    /// Runs at a time (threads).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Seeds per scene (the scene's seed, seed + 1, …).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Output folder (report.md, doe.json, doe.csv, PNGs, runs/).
    #[arg(long)]
    pub out: PathBuf,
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
    /// Replace tribo's earlier results in the output folder (other files
    /// there are kept); without it a folder that holds anything is refused.
    #[arg(long)]
    pub force: bool,
    /// Exit non-zero when any run raises a physical sanity flag (no
    /// contact, extrapolation beyond the library, footprint outside the
    /// sector; each run's summary.json → sanity, doe.json → sanity_flags).
    /// Without it the flags are warnings.
    #[arg(long)]
    pub strict: bool,
}

fn parse_interpolation(s: &str) -> Result<InterpolationMode, String> {
    s.parse()
}

/// Runs `tribo doe`.
pub fn run(args: DoeArgs) -> anyhow::Result<()> {
    let mut scenes = load_design(&args.design)?;
    for s in &mut scenes {
        if let Some(t) = args.travel {
            s.operating.travel_m = t;
            if s.operating.settle_travel_m >= t {
                s.operating.settle_travel_m = 0.0;
            }
        }
        if let Some(l) = &args.library {
            s.curves.library = Some(l.clone());
        }
        if let Some(m) = args.interpolation {
            s.curves.interpolation = Some(m);
        }
        if args.no_run_plots {
            s.effects.remove(Effect::Plots);
        }
        s.validate(&format!("design {} scene {}", args.design, s.name))?;
    }
    let opts = DoeOptions {
        jobs: args.jobs.max(1),
        repeats: args.repeats.max(1),
        run: RunOptions {
            root: args.root.clone(),
            run_fe_with: None,
            fe_jobs: 2,
            command: std::env::args().collect::<Vec<_>>().join(" "),
            depth_map_files: args.depth_maps,
        },
        title: format!(
            "Design of experiments: {} ({} scenes × {} seeds{})",
            args.design,
            scenes.len(),
            args.repeats.max(1),
            args.travel
                .map_or(String::new(), |s| format!(", travel s = {s} m"))
        ),
    };
    println!(
        "design {}: {} scenes × {} seeds, {} at a time → {}",
        args.design,
        scenes.len(),
        opts.repeats,
        opts.jobs,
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
    let out_dir = tribo::util::claim_out_dir(&args.out, args.force, "--out")?;
    let outcome = run_design(&scenes, &args.out, &opts, &done)?;
    out_dir.finish()?;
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
