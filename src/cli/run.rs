//! `tribo run SCENE --out DIR`: a whole scene end to end (particle → curve
//! library → dynamics → topography), computing only the scene's effects.

use anyhow::Context;
use clap::Args;
use std::path::PathBuf;
use tribo::scene::pipeline::{run_scene, RunOptions};
use tribo::scene::Scene;

/// Run a scene file end to end.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// Scene file (TOML; see scenes/example.toml).
    pub scene: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// When the scene's FE curve library is missing, run the FE pipeline
    /// (`tribo fe-prepare` then `tribo fe-run`, reusing cached jobs).
    #[arg(long)]
    pub run_fe: bool,
    /// FE jobs at a time for --run-fe (one per core is fastest).
    #[arg(long, default_value_t = 2)]
    pub fe_jobs: usize,
    /// Override the scene's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Project root for the scene's relative paths and the FE folders.
    #[arg(long, default_value = ".")]
    pub root: PathBuf,
    /// Replace tribo's earlier results in the output folder (other files
    /// there are kept); without it a folder that holds anything is refused.
    #[arg(long)]
    pub force: bool,
    /// Exit non-zero when the run raises a physical sanity flag (no
    /// contact, extrapolation beyond the library, footprint outside the
    /// sector; summary.json → sanity). Without it the flags are warnings.
    #[arg(long)]
    pub strict: bool,
}

/// Runs `tribo run`.
pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let mut scene = Scene::load(&args.scene)?;
    if let Some(s) = args.seed {
        scene.seed = s;
    }
    let opts = RunOptions {
        root: args.root.clone(),
        run_fe_with: if args.run_fe {
            Some(std::env::current_exe().context("cannot locate the tribo executable")?)
        } else {
            None
        },
        fe_jobs: args.fe_jobs.max(1),
        command: std::env::args().collect::<Vec<_>>().join(" "),
        depth_map_files: true,
    };
    println!(
        "scene {}: n_p = {}, v_T = {} m/s, F_g = {} N, travel {} m, seed {}",
        scene.name,
        scene.operating.n_particles,
        scene.operating.v_t_m_per_s,
        scene.operating.f_g_n,
        scene.operating.travel_m,
        scene.seed
    );
    println!("effects: {}", scene.effects.names().join(", "));
    let out_dir = tribo::util::claim_out_dir(&args.out, args.force, "--out")?;
    let r = run_scene(&scene, &args.out, &opts)?;
    out_dir.finish()?;
    println!("curve library: {}", r.library_label);
    let ts = &r.sim.timeseries;
    let i0 = r.sim.stats_start_index.min(ts.t_s.len());
    let n = (ts.t_s.len() - i0).max(1) as f64;
    let mean_fn = ts.fn_n[i0..].iter().sum::<f64>() / n;
    let mean_h0 = ts.h0_m[i0..].iter().sum::<f64>() / n;
    println!(
        "dynamics: {:.2} s simulated, {} steps, wall {:.1} s; mean F_N = {:.2} N (F_N/F_g = {:.4}), mean h0 = {:.4} mm, momentum check error {:.2e}",
        ts.t_s.last().copied().unwrap_or(0.0),
        r.sim.counters.steps_accepted,
        r.sim.wall_time_s,
        mean_fn,
        mean_fn / scene.operating.f_g_n,
        mean_h0 * 1e3,
        r.sim.momentum_window.relative_error
    );
    if r.sim.counters.extrapolated_evaluations > 0 {
        println!(
            "note: {} force evaluations beyond the library's last point (extended along the last segment)",
            r.sim.counters.extrapolated_evaluations
        );
    }
    match &r.depth {
        Some(d) => println!(
            "topography: {}×{} grid, max depth {:.3} µm, processed area {:.3} %, wall {:.1} s",
            d.nx,
            d.ny,
            d.max_depth_m() * 1e6,
            d.processed_fraction() * 100.0,
            r.topography_wall_time_s
        ),
        None => println!("topography: not requested (no grid allocated)"),
    }
    println!("wrote {} files to {}", r.files.len(), args.out.display());
    let sanity = tribo::dynamics::output::sanity(&r.sim);
    super::report_sanity(
        &format!("scene {}", scene.name),
        &sanity.messages(),
        args.strict,
    )
}
