//! The approach Δz(F) of the example particle's vertex-, edge- and
//! face-down jobs at the forces the dynamics uses (1, 10, 30, 100 N), as
//! the shipped library carries it (draft, meshes sized for 5 kN, read from
//! the library's Δz1/Δz2 on its force grid), against a ladder of jobs of
//! the same orientation whose meshes are sized for a small force target
//! (`--force-target`, default 150 N: the contact radius there is a small
//! fraction of the 5 kN one, so the same level resolves the small-force end
//! far better). The finest level of the small-target ladder is the
//! reference; the ladder's own step (standard → fine) says how converged it is.
//!
//! With `--ccx small,finite` every level's job is also run in CalculiX 3-D
//! (the same block mesh in quadratic tetrahedra, the particle's exact lower
//! surface as a rigid indenter), an independent code on the same route.
//!
//! A job's contact class comes from the hull: the vertices within
//! `--class-tol-um` (default 1 µm) of the lowest point along the pressing
//! direction: one = vertex, two = edge, three or more = face. One job per
//! class and body is taken (the first in the library's order).
//!
//! ```sh
//! cargo run --release --example fe_orientation_ladder -- [--levels standard,fine]
//!     [--force-target 150] [--bodies copper,steel] [--classes vertex,edge,face]
//!     [--library results/example-particle/library.json]
//!     [--out results/reference/example-orientation-ladder.json] [--work DIR] [--plan-only]
//! ```

use clap::Parser;
use nalgebra::Vector3;
use serde::Serialize;
use std::path::PathBuf;
use tribo::curves::CurveLibrary;
use tribo::fe::backend::run_job_blocking;
use tribo::fe::calculix::CcxKinematics;
use tribo::fe::calculix3d::{
    height_field_surface, posed_lower_surface, run_3d_blocking, Indent3dModel,
};
use tribo::fe::levels::AccuracyLevel;
use tribo::fe::manifest::Body;
use tribo::fe::prepare::plan_job;
use tribo::fe::reference::depth_at_force_mm;
use tribo::particle::Particle;

#[derive(Parser)]
struct Args {
    /// Levels of the small-target ladder, coarse to fine (the last is the reference).
    #[arg(long, default_value = "standard,fine", value_delimiter = ',')]
    levels: Vec<AccuracyLevel>,
    /// Force target of the ladder's jobs, N (≥ the largest probe force).
    #[arg(long, default_value_t = 150.0)]
    force_target: f64,
    /// Bodies (copper, steel).
    #[arg(long, default_value = "copper,steel", value_delimiter = ',')]
    bodies: Vec<Body>,
    /// Contact classes (vertex, edge, face).
    #[arg(long, default_value = "vertex,edge,face", value_delimiter = ',')]
    classes: Vec<String>,
    /// Height below which a hull vertex counts as touching first, µm.
    #[arg(long, default_value_t = 1.0)]
    class_tol_um: f64,
    /// The shipped library (its orientations and its draft Δz curves).
    #[arg(long, default_value = "results/example-particle/library.json")]
    library: PathBuf,
    /// Solver backend.
    #[arg(long, default_value = "dolfinx")]
    solver: String,
    /// Kinematics of the dolfinx jobs (small, finite).
    #[arg(long, default_value = "small")]
    kinematics: tribo::fe::job::Kinematics,
    /// Result file.
    #[arg(
        long,
        default_value = "results/reference/example-orientation-ladder.json"
    )]
    out: PathBuf,
    /// Folder for the job folders.
    #[arg(long)]
    work: Option<PathBuf>,
    /// Also run each level's job in CalculiX 3-D (`tribo::fe::calculix3d`)
    /// with these kinematics (small, finite), to the depth where the
    /// dolfinx job stopped (or its depth limit with `--no-dolfinx`).
    #[arg(long, value_delimiter = ',')]
    ccx: Vec<String>,
    /// Penalty factor of the CalculiX runs (K = factor·E/h_fine).
    #[arg(long, default_value_t = 10.0)]
    ccx_penalty: f64,
    /// CalculiX indenter: `hull` (the particle's exact lower surface) or
    /// `grid` (the P1 interpolant of the job's height field over the
    /// footprint, the surface the decks see).
    #[arg(long, default_value = "hull")]
    ccx_indenter: String,
    /// Skip the dolfinx runs (CalculiX only).
    #[arg(long, default_value_t = false)]
    no_dolfinx: bool,
    /// Depth of the CalculiX runs with `--no-dolfinx`, mm (default: the
    /// job's depth limit).
    #[arg(long)]
    ccx_depth_mm: Option<f64>,
    /// Print the chosen jobs and their mesh sizes, run nothing.
    #[arg(long, default_value_t = false)]
    plan_only: bool,
}

const PROBE_FORCES_N: [f64; 4] = [1.0, 10.0, 30.0, 100.0];

/// (F N, value or None where the curve does not reach F).
type AtForces = Vec<(f64, Option<f64>)>;

/// One curve of a job: where it comes from and Δz at the probe forces.
#[derive(Serialize)]
struct Curve {
    what: String,
    h_fine_mm: f64,
    half_width_mm: f64,
    dofs: Option<usize>,
    steps: Option<usize>,
    first_step_force_n: Option<f64>,
    cpu_s: Option<f64>,
    /// (F N, Δz µm).
    approach_um: AtForces,
    /// (depth mm, F N).
    curve: Vec<(f64, f64)>,
}

#[derive(Serialize)]
struct JobRow {
    class: String,
    body: String,
    orientation: usize,
    r_pressed: [f64; 3],
    /// Heights of the 2nd and 3rd lowest hull vertices above the first, µm.
    next_vertex_heights_um: [f64; 2],
    curves: Vec<Curve>,
    /// Per curve, (F N, Δz/Δz_ref − 1) against the last curve.
    errors: Vec<(String, AtForces)>,
}

/// The particle's vertex heights above the lowest one along `s` (the job
/// that presses the face along −`s` touches at the point of least v·`s`),
/// sorted, m.
fn heights_along(p: &Particle, s: &Vector3<f64>) -> Vec<f64> {
    let mut h: Vec<f64> = p.vertices_body_m.iter().map(|v| v.coords.dot(s)).collect();
    let lo = h.iter().copied().fold(f64::INFINITY, f64::min);
    for x in &mut h {
        *x -= lo;
    }
    h.sort_by(f64::total_cmp);
    h
}

fn class_of(h: &[f64], tol_m: f64) -> &'static str {
    match (h.get(1).copied(), h.get(2).copied()) {
        (Some(a), _) if a > tol_m => "vertex",
        (_, Some(b)) if b > tol_m => "edge",
        _ => "face",
    }
}

/// Δz (µm) at the probe forces from a (depth mm, F N) curve.
fn approach(curve: &[(f64, f64)]) -> AtForces {
    PROBE_FORCES_N
        .iter()
        .map(|&f| (f, depth_at_force_mm(curve, f).map(|d| d * 1e3)))
        .collect()
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    anyhow::ensure!(
        a.force_target >= 1.2 * PROBE_FORCES_N[3],
        "--force-target {} N must be at least 1.2 × {} N (the largest probe force)",
        a.force_target,
        PROBE_FORCES_N[3]
    );
    let lib = CurveLibrary::load(&a.library)?;
    let particle = Particle::builtin_example();
    anyhow::ensure!(
        lib.provenance.particle_hash == particle.hash,
        "{} is not the built-in example's library",
        a.library.display()
    );
    let h_max = lib.orientations.iter().map(|o| o.h_p_m).fold(0.0, f64::max);
    let backend = tribo::fe::run::backend_by_name(&a.solver)?;
    let work = a
        .work
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join("tribo-orientation-ladder"));
    let tol = a.class_tol_um * 1e-6;
    let mut rows = Vec::new();
    for &body in &a.bodies {
        let body_name = body.name();
        for class in &a.classes {
            anyhow::ensure!(
                ["vertex", "edge", "face"].contains(&class.as_str()),
                "--classes: unknown `{class}` (vertex, edge, face)"
            );
            // copper job of r: the point of least v·r touches; steel job of
            // −r: the point of least v·(−r).
            let found = lib.orientations.iter().enumerate().find_map(|(i, o)| {
                let r = Vector3::from(o.r_body);
                let s = if body == Body::Copper { r } else { -r };
                let h = heights_along(&particle, &s);
                (class_of(&h, tol) == class.as_str()).then_some((i, s, h))
            });
            let Some((i, s, h)) = found else {
                eprintln!("no {class}-down {body_name} job among the library's orientations");
                continue;
            };
            let o = &lib.orientations[i];
            let dz = if body == Body::Copper {
                &o.dz1_m
            } else {
                &o.dz2_m
            };
            let lib_curve: Vec<(f64, f64)> = dz
                .iter()
                .zip(&lib.force_grid_n)
                .map(|(d, f)| (d * 1e3, *f))
                .collect();
            let mut curves = vec![Curve {
                what: format!("library ({}, 5 kN target)", lib.provenance.accuracy),
                h_fine_mm: f64::NAN,
                half_width_mm: f64::NAN,
                dofs: None,
                steps: None,
                first_step_force_n: None,
                cpu_s: None,
                approach_um: approach(&lib_curve),
                curve: lib_curve,
            }];
            // the pressed face is along −(pressing axis): plan with r = s
            for &level in &a.levels {
                let label = format!("ladder o{i:02} {body_name} {class}-down {level}");
                let mut plan = plan_job(
                    &particle,
                    &s,
                    o.h_p_m,
                    h_max,
                    body,
                    level,
                    a.force_target,
                    label.clone(),
                );
                plan.input.control.kinematics = a.kinematics;
                let m = &plan.input.mesh;
                eprintln!(
                    "{label}: h_fine {:.4} mm, grading {}, block {:.2} mm, depth limit {:.3} mm, {} steps",
                    m.h_fine_m * 1e3,
                    m.grading,
                    m.half_width_m * 1e3,
                    plan.input.control.depth_max_m * 1e3,
                    plan.input.control.n_steps
                );
                if a.plan_only {
                    continue;
                }
                let dir = work.join(format!(
                    "o{i:02}-{body_name}-{level}-{}",
                    a.kinematics.as_str()
                ));
                let mut ccx_depth_mm = a
                    .ccx_depth_mm
                    .unwrap_or(plan.input.control.depth_max_m * 1e3);
                if !a.no_dolfinx {
                    let out = run_job_blocking(backend.as_ref(), &plan.input, &dir)?;
                    let curve: Vec<(f64, f64)> = out.curve_mm();
                    if let Some(last) = curve.last() {
                        ccx_depth_mm = last.0;
                    }
                    curves.push(Curve {
                        what: format!(
                            "{level}, {} N target, {}",
                            a.force_target,
                            a.kinematics.as_str()
                        ),
                        h_fine_mm: m.h_fine_m * 1e3,
                        half_width_mm: m.half_width_m * 1e3,
                        dofs: Some(out.dofs),
                        steps: Some(out.steps.len()),
                        first_step_force_n: out.steps.first().map(|s| s.force_n),
                        cpu_s: Some(out.solver_cpu_s),
                        approach_um: approach(&curve),
                        curve,
                    });
                }
                for kin in &a.ccx {
                    let k = match kin.as_str() {
                        "small" => CcxKinematics::Small,
                        "finite" => CcxKinematics::Finite,
                        o => anyhow::bail!("--ccx: unknown `{o}` (small, finite)"),
                    };
                    let mut model = Indent3dModel::for_job(&plan.input, k, ccx_depth_mm);
                    model.penalty_factor = a.ccx_penalty;
                    let cdir = work.join(format!(
                        "o{i:02}-{body_name}-{level}-ccx-{kin}-K{}-{}",
                        a.ccx_penalty, a.ccx_indenter
                    ));
                    let indenter = match a.ccx_indenter.as_str() {
                        "hull" => posed_lower_surface(&particle, &s),
                        "grid" => height_field_surface(
                            &plan.input.height_field,
                            model.indenter_half_width_mm,
                        )?,
                        o => anyhow::bail!("--ccx-indenter: unknown `{o}` (hull, grid)"),
                    };
                    let r = run_3d_blocking(&plan.input, &indenter, &model, &cdir)?;
                    eprintln!(
                        "  ccx {kin}: {} C3D10, {} contact faces, {} wedges, completed {}, {} increments, {:.0} CPU-s",
                        r.mesh.block_elements, r.mesh.contact_faces, r.mesh.indenter_elements,
                        r.completed, r.increments, r.cpu_s
                    );
                    curves.push(Curve {
                        what: format!(
                            "CalculiX 3-D {kin} on the {level} mesh, K = {}·E/h_fine, {} indenter",
                            a.ccx_penalty, a.ccx_indenter
                        ),
                        h_fine_mm: m.h_fine_m * 1e3,
                        half_width_mm: m.half_width_m * 1e3,
                        dofs: Some(3 * r.mesh.block_nodes),
                        steps: Some(r.curve.len()),
                        first_step_force_n: r.curve.iter().find(|p| p.1 > 0.0).map(|p| p.1),
                        cpu_s: Some(r.cpu_s),
                        approach_um: approach(&r.curve),
                        curve: r.curve,
                    });
                }
            }
            let reference = &curves[curves.len() - 1].approach_um;
            let errors = curves
                .iter()
                .map(|c| {
                    let e = c
                        .approach_um
                        .iter()
                        .zip(reference)
                        .map(|((f, d), (_, r))| (*f, d.zip(*r).map(|(d, r)| d / r - 1.0)))
                        .collect();
                    (c.what.clone(), e)
                })
                .collect();
            let row = JobRow {
                class: class.clone(),
                body: body_name.to_string(),
                orientation: i,
                r_pressed: [s.x, s.y, s.z],
                next_vertex_heights_um: [
                    h.get(1).copied().unwrap_or(f64::NAN) * 1e6,
                    h.get(2).copied().unwrap_or(f64::NAN) * 1e6,
                ],
                curves,
                errors,
            };
            for (what, e) in &row.errors {
                let cells: Vec<String> = e
                    .iter()
                    .map(|(f, x)| match x {
                        Some(x) => format!("{f} N {:+.1} %", 100.0 * x),
                        None => format!("{f} N -"),
                    })
                    .collect();
                eprintln!("  {class} {body_name} {what}: {}", cells.join(", "));
            }
            rows.push(row);
            if !a.plan_only {
                if let Some(p) = a.out.parent() {
                    std::fs::create_dir_all(p)?;
                }
                tribo::util::atomic_write_json(&a.out, &rows)?;
            }
        }
    }
    Ok(())
}
