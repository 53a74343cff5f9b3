//! The accuracy ladder of the FE stage (docs/model.md §4, "what accuracy costs in
//! time"): a rigid sphere R = 1 mm pressed 0.2 mm into copper and steel at
//! every accuracy level, through the `Backend` trait. Per level: F at
//! d = 0.01, 0.05, 0.1, 0.2 mm (from a cubic fit of ln F over ln d, as the
//! raw values jump when a ring of nodes enters contact), DOFs, Newton
//! iterations, CPU and wall time, the error against the finest level and a
//! Richardson estimate of the finest level's own error.
//!
//! ```sh
//! cargo run --release --example fe_ladder -- [--solver freefem|dolfinx]
//!     [--levels draft,standard,fine] [--materials copper,steel]
//!     [--out results/ladder-<solver>.json] [--work DIR]
//! ```
//! Runs one solver process at a time. Writes the JSON and prints a
//! Markdown table.

use clap::Parser;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;
use tribo::fe::backend::{run_job_blocking, JobInput, JobOutput, JobStatus};
use tribo::fe::job::Material;
use tribo::fe::levels::{mesh_and_control, AccuracyLevel};
use tribo::fe::sphere::{log_cubic_fit_force, sphere_height_field, tabor_pressure_ratio};

/// Command line of the ladder.
#[derive(Parser)]
struct Args {
    /// Levels to run, comma-separated (draft, standard, fine).
    #[arg(long, default_value = "draft,standard,fine", value_delimiter = ',')]
    levels: Vec<AccuracyLevel>,
    /// Materials, comma-separated (copper, steel).
    #[arg(long, default_value = "copper,steel", value_delimiter = ',')]
    materials: Vec<String>,
    /// Depth limit, mm.
    #[arg(long, default_value_t = 0.2)]
    depth_mm: f64,
    /// Solver backend (freefem, dolfinx).
    #[arg(long, default_value = "freefem")]
    solver: String,
    /// Kinematics of the block (small, finite; finite needs dolfinx).
    #[arg(long, default_value = "small")]
    kinematics: tribo::fe::job::Kinematics,
    /// Result file (default results/ladder-<solver>.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder for the job folders (default: a folder in the temp dir).
    #[arg(long)]
    work: Option<PathBuf>,
}

const R_M: f64 = 1e-3;
const PROBE_DEPTHS_MM: [f64; 4] = [0.01, 0.05, 0.1, 0.2];

#[derive(Serialize)]
struct LevelRun {
    level: AccuracyLevel,
    material: String,
    dofs: usize,
    steps: usize,
    newton_its: usize,
    cutbacks: usize,
    cpu_s: f64,
    wall_s: f64,
    status: JobStatus,
    /// (d mm, F N) per step.
    curve: Vec<(f64, f64)>,
    /// F at the probe depths from the fit, N (None where outside the data).
    f_fit_n: Vec<Option<f64>>,
    /// F/(2πRd σ_y0) at the probe depths.
    tabor_ratio: Vec<Option<f64>>,
    /// F_level / F_finest − 1 at the probe depths.
    err_vs_finest: Vec<Option<f64>>,
    h_fine_mm: f64,
    timings: serde_json::Value,
}

#[derive(Serialize)]
struct Richardson {
    material: String,
    depth_mm: f64,
    /// Observed order p from three levels with mesh refinement ratio 1.5
    /// (the load step halves per level as well, so p is an effective order).
    order: Option<f64>,
    /// Extrapolated F, N.
    f_extrapolated_n: Option<f64>,
    /// |F_fine − F_∞| / F_∞.
    fine_error_estimate: Option<f64>,
}

/// Richardson with a constant refinement ratio r: p from three values.
fn richardson(f: [f64; 3], r: f64) -> (Option<f64>, Option<f64>, Option<f64>) {
    let (d1, d2) = (f[0] - f[1], f[1] - f[2]);
    if d1 == 0.0 || d2 == 0.0 || d1.signum() != d2.signum() || d1.abs() <= d2.abs() {
        return (None, None, None);
    }
    let p = (d1 / d2).ln() / r.ln();
    let f_inf = f[2] - d2 / (r.powf(p) - 1.0);
    (Some(p), Some(f_inf), Some(((f[2] - f_inf) / f_inf).abs()))
}

fn material_named(name: &str) -> (Material, f64) {
    match name {
        "copper" | "cu" => (Material::copper(), 314e6),
        "steel" | "st" => (Material::steel_16mncr5(), 588e6),
        other => panic!("unknown material {other:?}: use copper or steel"),
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let ff = tribo::fe::run::backend_by_name(&args.solver)?;
    eprintln!("backend {} {}", ff.name(), ff.version()?);
    let out_path = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("results/ladder-{}.json", args.solver)));
    let work = args
        .work
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("tribo-fe-ladder-{}", args.solver)));
    let d_max_m = args.depth_mm * 1e-3;
    // contact radius at the depth limit: truncated sphere a = √(2Rd)
    let a_m = (2.0 * R_M * d_max_m).sqrt();
    let mut runs: Vec<LevelRun> = Vec::new();
    for mat_name in &args.materials {
        let (material, sigma0) = material_named(mat_name);
        for &level in &args.levels {
            let (mesh, mut control) = mesh_and_control(level, &material, a_m, d_max_m, 5000.0);
            control.kinematics = args.kinematics;
            let hw = 1.35 * a_m;
            let n = ((2.0 * hw / (0.5 * mesh.h_fine_m)).ceil() as usize + 1).max(41);
            let job = JobInput {
                material,
                mesh,
                control,
                height_field: sphere_height_field(R_M, hw, n),
                hull_planes: None,
                label: format!(
                    "ladder {} {mat_name} R=1mm {}",
                    level.name(),
                    args.kinematics.as_str()
                ),
            };
            let dir = work.join(format!(
                "{}-{mat_name}-{}",
                level.name(),
                args.kinematics.as_str()
            ));
            eprintln!("running {} {mat_name} in {}", level.name(), dir.display());
            let t0 = Instant::now();
            let out: JobOutput = run_job_blocking(ff.as_ref(), &job, &dir)?;
            let wall = t0.elapsed().as_secs_f64();
            let curve: Vec<(f64, f64)> = out.curve_mm();
            let f_fit: Vec<Option<f64>> = PROBE_DEPTHS_MM
                .iter()
                .map(|&d| log_cubic_fit_force(&curve, d))
                .collect();
            let tabor = f_fit
                .iter()
                .zip(PROBE_DEPTHS_MM)
                .map(|(f, d)| f.map(|f| tabor_pressure_ratio(f, R_M, d * 1e-3, sigma0)))
                .collect();
            eprintln!(
                "  {} DOFs, {} steps, {} its, cpu {:.1} s, wall {:.1} s, {:?}",
                out.dofs,
                out.steps.len(),
                out.steps.iter().map(|s| s.newton_its).sum::<usize>(),
                out.solver_cpu_s,
                wall,
                out.status
            );
            runs.push(LevelRun {
                level,
                material: mat_name.clone(),
                dofs: out.dofs,
                steps: out.steps.len(),
                newton_its: out.steps.iter().map(|s| s.newton_its).sum(),
                cutbacks: out.steps.iter().map(|s| s.cutbacks).sum(),
                cpu_s: out.solver_cpu_s,
                wall_s: wall,
                status: out.status.clone(),
                curve,
                f_fit_n: f_fit,
                tabor_ratio: tabor,
                err_vs_finest: vec![None; PROBE_DEPTHS_MM.len()],
                h_fine_mm: mesh.h_fine_m * 1e3,
                timings: out.timings.clone(),
            });
        }
    }
    // errors against the finest level run of each material
    let mut rich = Vec::new();
    for mat_name in &args.materials {
        let idx: Vec<usize> = (0..runs.len())
            .filter(|&i| &runs[i].material == mat_name)
            .collect();
        let Some(&finest) = idx.iter().max_by_key(|&&i| runs[i].level) else {
            continue;
        };
        let reference = runs[finest].f_fit_n.clone();
        for &i in &idx {
            runs[i].err_vs_finest = runs[i]
                .f_fit_n
                .iter()
                .zip(&reference)
                .map(|(f, r)| match (f, r) {
                    (Some(f), Some(r)) => Some(f / r - 1.0),
                    _ => None,
                })
                .collect();
        }
        let by_level = |l: AccuracyLevel| idx.iter().copied().find(|&i| runs[i].level == l);
        if let (Some(d), Some(s), Some(f)) = (
            by_level(AccuracyLevel::Draft),
            by_level(AccuracyLevel::Standard),
            by_level(AccuracyLevel::Fine),
        ) {
            for (k, &dp) in PROBE_DEPTHS_MM.iter().enumerate() {
                let vals = (runs[d].f_fit_n[k], runs[s].f_fit_n[k], runs[f].f_fit_n[k]);
                let (order, f_inf, err) = match vals {
                    (Some(a), Some(b), Some(c)) => richardson([a, b, c], 1.5),
                    _ => (None, None, None),
                };
                rich.push(Richardson {
                    material: mat_name.clone(),
                    depth_mm: dp,
                    order,
                    f_extrapolated_n: f_inf,
                    fine_error_estimate: err,
                });
            }
        }
    }
    let json = serde_json::json!({
        "format": "tribo-fe-ladder/1",
        "backend": ff.name(),
        "backend_version": ff.version()?,
        "indenter": "rigid sphere R = 1 mm",
        "probe_depths_mm": PROBE_DEPTHS_MM,
        "fit": "cubic least squares of ln F over ln d through the converged steps",
        "small_strain_note": "small-strain kinematics and contact at the reference configuration; finite strain lowers F by 7 % (copper) / 3 % (steel) at d/R = 0.1 and 15 % / 8 % at d/R = 0.2 (docs/validation/finite-strain.md)",
        "runs": runs,
        "richardson": rich,
    });
    tribo::util::atomic_write_json(&out_path, &json)?;

    // Markdown table
    let fmt = |v: Option<f64>, p: usize| v.map_or("–".to_string(), |x| format!("{x:.p$}"));
    println!("| material | level | DOFs | steps | Newton its | CPU s | wall s | F(0.01) N | F(0.05) N | F(0.1) N | F(0.2) N | err vs finest at 0.05/0.1/0.2 | F/(2πRdσ0) at 0.1 |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &runs {
        let errs: Vec<String> = r.err_vs_finest[1..]
            .iter()
            .map(|e| e.map_or("–".into(), |x| format!("{:+.1} %", 100.0 * x)))
            .collect();
        println!(
            "| {} | {} | {} | {} | {} | {:.1} | {:.1} | {} | {} | {} | {} | {} | {} |",
            r.material,
            r.level.name(),
            r.dofs,
            r.steps,
            r.newton_its,
            r.cpu_s,
            r.wall_s,
            fmt(r.f_fit_n[0], 1),
            fmt(r.f_fit_n[1], 1),
            fmt(r.f_fit_n[2], 1),
            fmt(r.f_fit_n[3], 1),
            errs.join(" / "),
            fmt(r.tabor_ratio[2], 2),
        );
    }
    if !rich.is_empty() {
        println!();
        println!("| material | d mm | observed order p | F∞ (Richardson) N | fine-level error estimate |");
        println!("|---|---|---|---|---|");
        for q in &rich {
            println!(
                "| {} | {} | {} | {} | {} |",
                q.material,
                q.depth_mm,
                fmt(q.order, 2),
                fmt(q.f_extrapolated_n, 1),
                q.fine_error_estimate
                    .map_or("n/a (not monotone)".into(), |e| format!(
                        "{:.2} %",
                        100.0 * e
                    )),
            );
        }
    }
    eprintln!("wrote {}", out_path.display());
    Ok(())
}
