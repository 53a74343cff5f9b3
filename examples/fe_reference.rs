//! Small-strain reference curves of a rigid sphere R = 1 mm on copper and
//! 16MnCr5 (docs/model.md §1.2) from the axisymmetric deck
//! ([`tribo::fe::reference`]), converged by its own mesh and load-step
//! ladders: mesh levels (sizes shrink by √2 per level) at 40 geometric
//! steps, and a load-step ladder on the coarsest mesh with graded depths
//! ([`tribo::fe::reference::graded_depths_mm`], n = 40, 80, …). The
//! reference is the finest step run plus the mesh correction (finest minus
//! coarsest level) plus the first-order step extrapolation; its error
//! estimate combines the mesh correction and the step extrapolation. A run
//! folder whose steps file is complete for the same inputs is reused, so an
//! interrupted ladder resumes. Per material:
//! F at d = 0.01, 0.02, 0.05, 0.1, 0.2 mm and the approach (depth) at
//! F = 1, 10, 30, 100 N, each with an error estimate (Richardson over the
//! mesh levels, plus the step-doubling difference), DOFs and CPU per run.
//!
//! ```sh
//! cargo run --release --example fe_reference -- [--materials copper,steel]
//!     [--levels 0,1,2] [--steps 40] [--out results/reference/sphere-R1mm-small.json]
//!     [--work DIR]
//! ```

use clap::Parser;
use serde::Serialize;
use std::path::PathBuf;
use tribo::fe::job::Material;
use tribo::fe::reference::{
    depth_at_force_mm, force_at_depth, geometric_depths_mm, graded_depths_mm, run_axisym,
    AxisymCurve, AxisymIndenter, AxisymMesh, AxisymRun,
};

#[derive(Parser)]
struct Args {
    /// Materials, comma-separated (copper, steel).
    #[arg(long, default_value = "copper,steel", value_delimiter = ',')]
    materials: Vec<String>,
    /// Mesh levels of the ladder (0 coarsest), comma-separated.
    #[arg(long, default_value = "0,1,2", value_delimiter = ',')]
    levels: Vec<u32>,
    /// Load steps (geometric depths from 20 nm to the depth limit) of the mesh ladder.
    #[arg(long, default_value_t = 40)]
    steps: usize,
    /// Step ladder on the coarsest mesh: n of the graded depths, comma-separated.
    #[arg(long, default_value = "40,80", value_delimiter = ',')]
    step_ladder: Vec<usize>,
    /// Depth limit, mm.
    #[arg(long, default_value_t = 0.2)]
    depth_mm: f64,
    /// Result file.
    #[arg(long, default_value = "results/reference/sphere-R1mm-small.json")]
    out: PathBuf,
    /// Folder for the run folders (default: a folder in the temp dir).
    #[arg(long)]
    work: Option<PathBuf>,
}

const R_MM: f64 = 1.0;
const PROBE_DEPTHS_MM: [f64; 5] = [0.01, 0.02, 0.05, 0.1, 0.2];
const PROBE_FORCES_N: [f64; 4] = [1.0, 10.0, 30.0, 100.0];
const D0_MM: f64 = 2e-5;
const RC_MM: f64 = 0.9;
const PENALTY_FACTOR: f64 = 100.0;
const NEWTON_RTOL: f64 = 1e-9;

#[derive(Serialize)]
struct Run {
    material: String,
    mesh_level: u32,
    steps: usize,
    /// Graded depths (step ladder) rather than geometric (mesh ladder).
    graded: bool,
    mesh: AxisymMesh,
    dofs: usize,
    newton_its: usize,
    cpu_s: f64,
    f_at_depth_n: Vec<Option<f64>>,
    depth_at_force_mm: Vec<Option<f64>>,
    curve: Vec<(f64, f64)>,
}

#[derive(Serialize)]
struct Value {
    /// Value of the finest mesh, extrapolated in the step size.
    value: f64,
    /// Estimated absolute error (Richardson mesh estimate ⊕ step difference).
    err_abs: f64,
    /// err_abs / value.
    err_rel: f64,
    /// Observed mesh order (None where the three levels are not monotone).
    mesh_order: Option<f64>,
}

#[derive(Serialize)]
struct MaterialRef {
    material: String,
    /// d mm → F N.
    force_at_depth: Vec<(f64, Option<Value>)>,
    /// F N → approach (depth) mm.
    depth_at_force: Vec<(f64, Option<Value>)>,
}

#[derive(Serialize)]
struct Output {
    what: &'static str,
    sphere_radius_mm: f64,
    deck: &'static str,
    penalty_factor: f64,
    newton_rtol: f64,
    command: String,
    references: Vec<MaterialRef>,
    runs: Vec<Run>,
}

/// Finest value with its error: mesh values `m` (coarse → fine, same step
/// count) and `step_diff`, the value at the base step count minus the
/// value at half of it (coarsest mesh). The load path converges first
/// order in the increment, so the base step count carries an error ≈
/// `step_diff` and the value is extrapolated by it; the mesh error of the
/// finest level is Richardson's |m2 − m1|/(r^p − 1) with the observed
/// order p (r = √2), or |m2 − m1| when p is not defined.
fn combine(m: &[f64], step_diff: f64) -> Value {
    let n = m.len();
    let (mesh_err, order) = if n >= 3 {
        let (a, b, c) = (m[n - 3], m[n - 2], m[n - 1]);
        let q = (b - a) / (c - b);
        if q > 1.0 && (c - b).abs() > 0.0 {
            let p = q.ln() / std::f64::consts::SQRT_2.ln();
            ((c - b).abs() / (q - 1.0), Some(p))
        } else {
            ((c - b).abs(), None)
        }
    } else if n == 2 {
        ((m[1] - m[0]).abs(), None)
    } else {
        (0.0, None)
    };
    let step_err = step_diff.abs();
    let value = m[n - 1] + step_diff;
    let err = (mesh_err * mesh_err + step_err * step_err).sqrt();
    Value {
        value,
        err_abs: err,
        err_rel: err / value.abs(),
        mesh_order: order,
    }
}

/// The curve of a finished run in `dir` if its depths file matches `run`'s
/// depths (mesh and material are in the folder name and the fixed
/// constants of this example).
fn reuse(run: &AxisymRun, dir: &std::path::Path) -> Option<AxisymCurve> {
    let depths = std::fs::read_to_string(dir.join("depths.txt")).ok()?;
    let mut want = format!("{}\n", run.depths_mm.len());
    for d in &run.depths_mm {
        want.push_str(&format!("{d:.12e}\n"));
    }
    if depths != want {
        return None;
    }
    let text = std::fs::read_to_string(dir.join("steps.csv")).ok()?;
    tribo::fe::reference::parse_steps(&text).ok()
}

/// Reference value and error from the mesh ladder values `m` (coarse →
/// fine, geometric steps) and the step ladder values `s` (n ascending,
/// coarsest mesh): finest step value + step extrapolation (first order:
/// s_last − s_prev) + mesh correction (m_last − m_first).
fn reference_value(m: &[f64], s: &[f64]) -> Value {
    let mesh_corr = m[m.len() - 1] - m[0];
    let step_corr = if s.len() >= 2 {
        s[s.len() - 1] - s[s.len() - 2]
    } else {
        0.0
    };
    let v = combine(&[s[s.len() - 1] + mesh_corr], step_corr);
    let err = (mesh_corr * mesh_corr + step_corr * step_corr).sqrt();
    Value {
        value: v.value,
        err_abs: err,
        err_rel: err / v.value.abs(),
        mesh_order: None,
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let work = match &args.work {
        Some(w) => w.clone(),
        None => std::env::temp_dir().join(format!("tribo-fe-reference-{}", std::process::id())),
    };
    let mut runs = Vec::new();
    let mut refs = Vec::new();
    for name in &args.materials {
        let material = match name.as_str() {
            "copper" => Material::copper(),
            "steel" => Material::steel_16mncr5(),
            other => anyhow::bail!("unknown material {other:?}: use copper or steel"),
        };
        let mut plan: Vec<(u32, usize, bool)> = args
            .levels
            .iter()
            .map(|&l| (l, args.steps, false))
            .collect();
        let coarsest = *args.levels.iter().min().unwrap_or(&0);
        plan.extend(args.step_ladder.iter().map(|&n| (coarsest, n, true)));
        let mut curves: Vec<(u32, usize, bool, AxisymCurve)> = Vec::new();
        for (level, steps, graded) in plan {
            let depths_mm = if graded {
                graded_depths_mm(D0_MM, args.depth_mm, steps)
            } else {
                geometric_depths_mm(D0_MM, args.depth_mm, steps)
            };
            let run = AxisymRun {
                material,
                indenter: AxisymIndenter::Sphere { radius_mm: R_MM },
                mesh: AxisymMesh::level(level, RC_MM),
                depths_mm,
                penalty_factor: PENALTY_FACTOR,
                newton_rtol: NEWTON_RTOL,
            };
            let tag = if graded { "G" } else { "N" };
            let dir = work.join(format!("{name}-L{level}-{tag}{steps}"));
            let c = match reuse(&run, &dir) {
                Some(c) => c,
                None => run_axisym(&run, &dir)?,
            };
            eprintln!(
                "{name} level {level} {} {steps}: {} steps, {} DOF, {} Newton its, {:.1} CPU-s",
                if graded { "graded" } else { "geometric" },
                c.curve.len(),
                c.dofs,
                c.newton_its,
                c.cpu_s
            );
            runs.push(Run {
                material: name.clone(),
                mesh_level: level,
                steps,
                graded,
                mesh: run.mesh,
                dofs: c.dofs,
                newton_its: c.newton_its,
                cpu_s: c.cpu_s,
                f_at_depth_n: PROBE_DEPTHS_MM
                    .iter()
                    .map(|&d| force_at_depth(&c.curve, d))
                    .collect(),
                depth_at_force_mm: PROBE_FORCES_N
                    .iter()
                    .map(|&f| depth_at_force_mm(&c.curve, f))
                    .collect(),
                curve: c.curve.clone(),
            });
            curves.push((level, steps, graded, c));
        }
        let mut mesh_runs: Vec<&(u32, usize, bool, AxisymCurve)> =
            curves.iter().filter(|c| !c.2).collect();
        mesh_runs.sort_by_key(|c| c.0);
        let mut step_runs: Vec<&(u32, usize, bool, AxisymCurve)> =
            curves.iter().filter(|c| c.2).collect();
        step_runs.sort_by_key(|c| c.1);
        let pick = |f: &dyn Fn(&AxisymCurve) -> Option<f64>| -> Option<Value> {
            let m: Option<Vec<f64>> = mesh_runs.iter().map(|c| f(&c.3)).collect();
            let s: Option<Vec<f64>> = step_runs.iter().map(|c| f(&c.3)).collect();
            let (m, s) = (m?, s?);
            if m.is_empty() || s.is_empty() {
                return None;
            }
            Some(reference_value(&m, &s))
        };
        refs.push(MaterialRef {
            material: name.clone(),
            force_at_depth: PROBE_DEPTHS_MM
                .iter()
                .map(|&d| (d, pick(&|c| force_at_depth(&c.curve, d))))
                .collect(),
            depth_at_force: PROBE_FORCES_N
                .iter()
                .map(|&f| (f, pick(&|c| depth_at_force_mm(&c.curve, f))))
                .collect(),
        });
    }
    println!("| material | quantity | reference | est. error |");
    println!("|---|---|---|---|");
    for r in &refs {
        for (d, v) in &r.force_at_depth {
            if let Some(v) = v {
                println!(
                    "| {} | F(d = {d} mm) | {:.4} N | ±{:.2} % |",
                    r.material,
                    v.value,
                    100.0 * v.err_rel
                );
            }
        }
        for (f, v) in &r.depth_at_force {
            if let Some(v) = v {
                println!(
                    "| {} | d(F = {f} N) | {:.4} µm | ±{:.2} % |",
                    r.material,
                    1e3 * v.value,
                    100.0 * v.err_rel
                );
            }
        }
    }
    let out = Output {
        what: "small-strain reference: rigid sphere on a block, 2-D axisymmetric FreeFEM, converged by mesh and step ladders",
        sphere_radius_mm: R_MM,
        deck: "templates/reference/axisym.edp",
        penalty_factor: PENALTY_FACTOR,
        newton_rtol: NEWTON_RTOL,
        command: std::env::args().collect::<Vec<_>>().join(" "),
        references: refs,
        runs,
    };
    if let Some(p) = args.out.parent() {
        std::fs::create_dir_all(p)?;
    }
    tribo::util::atomic_write_json(&args.out, &out)?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}
