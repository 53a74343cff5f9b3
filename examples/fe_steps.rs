//! Load-step convergence of the FE stage (the "load steps" table of README):
//! the built-in example particle's jobs at the draft mesh, rerun with 8, 16,
//! 32, 64, 128 and 256 planned depth increments, everything else equal. The
//! plastic load path of the backward-Euler return map converges to first
//! order in the increment; under a sharp vertex the error is largest. Per
//! run: steps, Newton iterations, CPU time, and the force error against the
//! finest run at the coarse run's own step depths where the finest run
//! carries ≥ 1 % of its final force (the fine curve is interpolated
//! linearly between its close steps) and at a common depth.
//!
//! ```sh
//! cargo run --release --example fe_steps -- [--solver dolfinx|freefem]
//!     [--jobs o00-st,o00-cu] [--steps 8,16,32,64,128,256]
//!     [--out results/steps-<solver>.json] [--work DIR]
//! ```
//! `o00` is the example's vertex-down orientation (a sharp vertex, the
//! worst case); any job id of the draft manifest can be given.

use clap::Parser;
use serde::Serialize;
use std::path::PathBuf;
use tribo::fe::backend::{run_job_blocking, JobInput};
use tribo::fe::levels::AccuracyLevel;
use tribo::fe::prepare::{prepare, PrepareOptions};
use tribo::particle::Particle;

/// Command line of the step study.
#[derive(Parser)]
struct Args {
    /// Solver backend (freefem, dolfinx).
    #[arg(long, default_value = "dolfinx")]
    solver: String,
    /// Job ids of the example's draft manifest, comma-separated.
    #[arg(long, default_value = "o00-st,o00-cu", value_delimiter = ',')]
    jobs: Vec<String>,
    /// Planned step counts, comma-separated, finest last.
    #[arg(long, default_value = "8,16,32,64,128,256", value_delimiter = ',')]
    steps: Vec<usize>,
    /// Result file (default results/steps-<solver>.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder for the job folders (default: a folder in the temp dir).
    #[arg(long)]
    work: Option<PathBuf>,
}

#[derive(Serialize)]
struct StepRun {
    job: String,
    planned_steps: usize,
    steps: usize,
    newton_its: usize,
    cutbacks: usize,
    cpu_s: f64,
    /// (d mm, F N) per step.
    curve: Vec<(f64, f64)>,
    /// Largest |F/F_finest − 1| at this run's own step depths where the
    /// finest run carries ≥ 1 % of its final force.
    worst_err: Option<f64>,
    /// F/F_finest − 1 at the common depth.
    err_at_common_depth: Option<f64>,
}

/// Force at depth `x` (mm) by linear interpolation (None outside the curve).
fn force_at(c: &[(f64, f64)], x: f64) -> Option<f64> {
    let i = c.windows(2).position(|w| w[0].0 <= x && x <= w[1].0)?;
    let t = (x - c[i].0) / (c[i + 1].0 - c[i].0);
    Some(c[i].1 + t * (c[i + 1].1 - c[i].1))
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let backend = tribo::fe::run::backend_by_name(&args.solver)?;
    let out_path = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("results/steps-{}.json", args.solver)));
    let work = args
        .work
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("tribo-fe-steps-{}", args.solver)));
    let particle = Particle::builtin_example();
    let mut opts = PrepareOptions::new(AccuracyLevel::Draft);
    opts.out_dir = work.join("prepare");
    let summary = prepare(&particle, backend.as_ref(), &opts)?;
    let m = summary.manifest;
    let mut runs: Vec<StepRun> = Vec::new();
    for id in &args.jobs {
        let Some(job) = m.jobs.iter().find(|j| &j.id == id) else {
            anyhow::bail!("no job {id:?} in the example's draft manifest (ids like o00-st)");
        };
        let o = &m.orientations[job.orientation];
        let r = nalgebra::Vector3::from(o.r_body);
        let hf = tribo::particle::lower_surface_height_field(
            &particle,
            &r,
            job.heightfield_half_width_m,
            job.heightfield_n,
        );
        let first = runs.len();
        for &n in &args.steps {
            let mut control = job.control;
            control.n_steps = n;
            let input = JobInput {
                material: job.material,
                mesh: job.mesh,
                control,
                height_field: hf.clone(),
                hull_planes: None,
                label: format!("step study {id} {n} steps"),
            };
            let dir = work.join(format!("{id}-{n}"));
            eprintln!("running {id} with {n} planned steps in {}", dir.display());
            let out = run_job_blocking(backend.as_ref(), &input, &dir)?;
            runs.push(StepRun {
                job: id.clone(),
                planned_steps: n,
                steps: out.steps.len(),
                newton_its: out.steps.iter().map(|s| s.newton_its).sum(),
                cutbacks: out.steps.iter().map(|s| s.cutbacks).sum(),
                cpu_s: out.solver_cpu_s,
                curve: out.curve_mm(),
                worst_err: None,
                err_at_common_depth: None,
            });
        }
        // errors against the finest run of this job
        let reference = runs.last().map(|r| r.curve.clone()).unwrap_or_default();
        let common = runs[first..]
            .iter()
            .filter_map(|r| r.curve.last().map(|p| p.0))
            .fold(f64::INFINITY, f64::min);
        let f_ref_common = force_at(&reference, common);
        // Relative errors are compared where the reference carries at least
        // 1 % of its final force (the first contacts touch single quadrature
        // points: F = 0 exactly until one penetrates, then a jump).
        let f_floor = 0.01 * reference.last().map_or(0.0, |p| p.1);
        for r in &mut runs[first..] {
            r.worst_err = r
                .curve
                .iter()
                .filter_map(|&(d, f)| force_at(&reference, d).map(|fr| (f, fr)))
                .filter(|&(_, fr)| fr >= f_floor && fr > 0.0)
                .map(|(f, fr)| (f / fr - 1.0).abs())
                .reduce(f64::max);
            r.err_at_common_depth = match (force_at(&r.curve, common), f_ref_common) {
                (Some(f), Some(fr)) => Some(f / fr - 1.0),
                _ => None,
            };
        }
        println!("\n{id}: common depth {common:.3} mm");
    }
    let json = serde_json::json!({
        "format": "tribo-fe-steps/1",
        "backend": backend.name(),
        "backend_version": backend.version()?,
        "particle": "built-in example",
        "level_mesh": "draft",
        "runs": runs,
    });
    tribo::util::atomic_write_json(&out_path, &json)?;
    println!("| job | planned steps | steps | Newton its | CPU s | worst error vs finest | error at common depth |");
    println!("|---|---|---|---|---|---|---|");
    let pct = |v: Option<f64>| v.map_or("–".into(), |x| format!("{:+.2} %", 100.0 * x));
    for r in &runs {
        println!(
            "| {} | {} | {} | {} | {:.1} | {} | {} |",
            r.job,
            r.planned_steps,
            r.steps,
            r.newton_its,
            r.cpu_s,
            r.worst_err
                .map_or("–".into(), |x| format!("{:.2} %", 100.0 * x)),
            pct(r.err_at_common_depth)
        );
    }
    eprintln!("wrote {}", out_path.display());
    Ok(())
}
