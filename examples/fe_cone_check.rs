//! A sharp tip against the truth: a rigid cone H = s·ρ (the canonical
//! sharp vertex) pressed into copper and steel, small strain, in the 3-D
//! decks on the meshes the route plans for a vertex-down job
//! (`fe::prepare::plan_job_for_surface`, the same sizing rules as
//! `fe-prepare`, force target `--force-target`), against the 2-D
//! axisymmetric FreeFEM reference of the same cone and material converged
//! by its own mesh ladder (`fe::reference`, `AxisymIndenter::Cone`).
//! With `--ccx` every 3-D level also runs in CalculiX (the same block
//! mesh in C3D10, the cone as a rigid faceted surface).
//!
//! Reported: the approach Δz (the depth) at 1 / 10 / 30 / 100 N and the
//! force at fixed depths, each against the finest axisymmetric level.
//!
//! ```sh
//! cargo run --release --example fe_cone_check -- [--slope 0.358]
//!     [--levels draft,standard,fine] [--bodies copper,steel] [--axisym-levels 0,1,2]
//!     [--ccx] [--out results/reference/cone-check.json] [--work DIR] [--plan-only]
//!     [--kinematics small|finite] [--ccx-axi-levels 0,1]
//! ```
//! With `--ccx-axi-levels` a CalculiX axisymmetric ladder of the cone runs
//! too (small strain: checked against the FreeFEM one; finite strain
//! (NLGEOM): the reference of the finite-strain 3-D jobs, which press a
//! 64-facet pyramid inscribed in the cone as hull planes on mesh bands).

use clap::Parser;
use serde::Serialize;
use std::path::PathBuf;
use tribo::fe::backend::run_job_blocking;
use tribo::fe::calculix::{run_blocking, AxiSphereModel, CcxKinematics};
use tribo::fe::calculix3d::{run_3d_blocking, Indent3dModel, RigidIndenter};
use tribo::fe::job::{HullPlanes, Kinematics};
use tribo::fe::levels::AccuracyLevel;
use tribo::fe::manifest::Body;
use tribo::fe::prepare::plan_job_for_surface;
use tribo::fe::reference::{
    depth_at_force_mm, force_at_depth, geometric_depths_mm, run_axisym, AxisymIndenter, AxisymMesh,
    AxisymRun,
};
use tribo::fe::sphere::cone_height_field;

#[derive(Parser)]
struct Args {
    /// Cone slope s (rise per unit radius; 0.358 is the Berkovich-equivalent 70.3° cone).
    #[arg(long, default_value_t = 0.358)]
    slope: f64,
    /// 3-D levels.
    #[arg(long, default_value = "draft,standard,fine", value_delimiter = ',')]
    levels: Vec<AccuracyLevel>,
    /// Bodies (copper, steel).
    #[arg(long, default_value = "copper,steel", value_delimiter = ',')]
    bodies: Vec<Body>,
    /// Levels of the axisymmetric reference ladder (the last is the reference).
    #[arg(long, default_value = "0,1,2", value_delimiter = ',')]
    axisym_levels: Vec<u32>,
    /// Force target of the 3-D jobs, N (≥ 1.2 × 100 N).
    #[arg(long, default_value_t = 150.0)]
    force_target: f64,
    /// 3-D solver backend.
    #[arg(long, default_value = "dolfinx")]
    solver: String,
    /// Also run each 3-D level in CalculiX (small strain).
    #[arg(long, default_value_t = false)]
    ccx: bool,
    /// Skip the dolfinx runs.
    #[arg(long, default_value_t = false)]
    no_dolfinx: bool,
    /// Result file.
    #[arg(long, default_value = "results/reference/cone-check.json")]
    out: PathBuf,
    /// Folder for the job folders.
    #[arg(long)]
    work: Option<PathBuf>,
    /// Print the planned 3-D jobs, run nothing.
    #[arg(long, default_value_t = false)]
    plan_only: bool,
    /// Kinematics of the 3-D dolfinx jobs and of the CalculiX axisymmetric
    /// ladder: small, or finite (the 3-D job presses a 64-facet pyramid
    /// inscribed in the cone as hull planes, on mesh bands, as a finite-strain
    /// vertex job of fe-prepare does).
    #[arg(long, default_value = "small")]
    kinematics: Kinematics,
    /// Levels of a CalculiX axisymmetric ladder of the cone (CAX8, element
    /// size 8 µm·2^−level at the tip) at `--kinematics`; with finite strain
    /// its last level is the reference.
    #[arg(long, value_delimiter = ',')]
    ccx_axi_levels: Vec<u32>,
}

/// Facets of the pyramid that stands for the cone in finite-strain 3-D jobs.
const PYRAMID_FACETS: usize = 64;

/// The cone H = s·r as the planes of a regular pyramid of `n` facets
/// inscribed in it (H_pyramid = s·r·cos(φ − φ_k) ≥ s·r·cos(π/n)).
fn pyramid_planes(slope: f64, n: usize, smoothing_m: f64) -> HullPlanes {
    let planes = (0..n)
        .map(|k| {
            let phi = 2.0 * std::f64::consts::PI * (k as f64 + 0.5) / n as f64;
            [slope * phi.cos(), slope * phi.sin(), 0.0]
        })
        .collect();
    HullPlanes {
        planes,
        smoothing_m,
    }
}

const PROBE_FORCES_N: [f64; 4] = [1.0, 10.0, 30.0, 100.0];
const PROBE_DEPTHS_UM: [f64; 5] = [2.0, 5.0, 10.0, 20.0, 50.0];

/// (probe x, value or None where the curve does not reach it).
type AtProbes = Vec<(f64, Option<f64>)>;

/// One curve and its values at the probes.
#[derive(Serialize)]
struct Curve {
    what: String,
    dofs: Option<usize>,
    cpu_s: f64,
    /// (F N, Δz µm).
    approach_um: AtProbes,
    /// (d µm, F N).
    force_n: AtProbes,
    /// (F N, Δz/Δz_ref − 1) against the reference.
    approach_err: AtProbes,
    /// (d µm, F/F_ref − 1).
    force_err: AtProbes,
    /// (depth mm, F N).
    curve: Vec<(f64, f64)>,
}

#[derive(Serialize)]
struct BodyRow {
    body: String,
    slope: f64,
    curves: Vec<Curve>,
}

fn probes(curve: &[(f64, f64)]) -> (AtProbes, AtProbes) {
    (
        PROBE_FORCES_N
            .iter()
            .map(|&f| (f, depth_at_force_mm(curve, f).map(|d| d * 1e3)))
            .collect(),
        PROBE_DEPTHS_UM
            .iter()
            .map(|&d| (d, force_at_depth(curve, d * 1e-3)))
            .collect(),
    )
}

fn rel(a: &[(f64, Option<f64>)], r: &[(f64, Option<f64>)]) -> AtProbes {
    a.iter()
        .zip(r)
        .map(|(&(x, v), &(_, w))| (x, v.zip(w).map(|(v, w)| v / w - 1.0)))
        .collect()
}

fn curve_row(what: String, dofs: Option<usize>, cpu_s: f64, curve: Vec<(f64, f64)>) -> Curve {
    let (approach_um, force_n) = probes(&curve);
    Curve {
        what,
        dofs,
        cpu_s,
        approach_um,
        force_n,
        approach_err: Vec::new(),
        force_err: Vec::new(),
        curve,
    }
}

/// The cone as a rigid faceted surface for CalculiX: the tip, then rings
/// at radii growing by 1.25 from `r0_mm` to `r1_mm`, `n_theta` facets per
/// ring (vertices on the cone, so the facets lie inside it by at most
/// 1 − cos(π/n_theta) of the radius).
fn faceted_cone(slope: f64, r0_mm: f64, r1_mm: f64, n_theta: usize) -> RigidIndenter {
    let mut radii = vec![r0_mm];
    while *radii.last().unwrap_or(&r1_mm) < r1_mm {
        let r = radii[radii.len() - 1] * 1.25;
        radii.push(r.min(r1_mm));
    }
    let mut vertices_mm = vec![[0.0, 0.0, 0.0]];
    for &r in &radii {
        for k in 0..n_theta {
            let t = 2.0 * std::f64::consts::PI * k as f64 / n_theta as f64;
            vertices_mm.push([r * t.cos(), r * t.sin(), slope * r]);
        }
    }
    let ring = |i: usize, k: usize| 1 + i * n_theta + k % n_theta;
    let mut triangles = Vec::new();
    for k in 0..n_theta {
        triangles.push([0, ring(0, k), ring(0, k + 1)]);
    }
    for i in 0..radii.len() - 1 {
        for k in 0..n_theta {
            triangles.push([ring(i, k), ring(i + 1, k), ring(i + 1, k + 1)]);
            triangles.push([ring(i, k), ring(i + 1, k + 1), ring(i, k + 1)]);
        }
    }
    RigidIndenter {
        vertices_mm,
        triangles,
    }
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    anyhow::ensure!(
        a.slope > 0.0 && a.slope.is_finite(),
        "--slope {} must be positive",
        a.slope
    );
    anyhow::ensure!(
        a.force_target >= 1.2 * PROBE_FORCES_N[3],
        "--force-target {} N must be at least 1.2 × {} N",
        a.force_target,
        PROBE_FORCES_N[3]
    );
    let backend = tribo::fe::run::backend_by_name(&a.solver)?;
    let work = a
        .work
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join("tribo-cone-check"));
    let mut rows = Vec::new();
    for &body in &a.bodies {
        let body_name = body.name();
        let material = body.material();
        // depth of the force target at a fully plastic mean pressure 2.8·σ_y
        // (a = d/s), with a margin: the reference covers every probe force
        let sy = material.initial_yield_pa();
        let d_target_mm =
            a.slope * (a.force_target / (2.8 * sy * std::f64::consts::PI)).sqrt() * 1e3;
        let mut curves = Vec::new();
        if !a.plan_only {
            let ccx_kin = match a.kinematics {
                Kinematics::Small => CcxKinematics::Small,
                Kinematics::Finite => CcxKinematics::Finite,
            };
            for &level in &a.ccx_axi_levels {
                let m = AxiSphereModel::cone_reference(
                    material,
                    ccx_kin,
                    a.slope,
                    1.5 * d_target_mm,
                    level,
                    0.008,
                );
                let dir = work.join(format!(
                    "{body_name}-ccx-axi-{}-L{level}",
                    a.kinematics.as_str()
                ));
                let r = run_blocking(&m, &dir)?;
                eprintln!(
                    "{body_name} CalculiX axisymmetric {} level {level}: completed {}, {} increments, {:.0} CPU-s",
                    a.kinematics.as_str(),
                    r.completed,
                    r.increments,
                    r.cpu_s
                );
                curves.push(curve_row(
                    format!(
                        "axisymmetric CalculiX {} level {level}",
                        a.kinematics.as_str()
                    ),
                    None,
                    r.cpu_s,
                    r.curve,
                ));
            }
            for &level in &a.axisym_levels {
                let run = AxisymRun {
                    material,
                    indenter: AxisymIndenter::Cone { slope: a.slope },
                    mesh: AxisymMesh::level(level, 1.5 * d_target_mm / a.slope),
                    depths_mm: geometric_depths_mm(2e-4, 1.5 * d_target_mm, 40),
                    penalty_factor: 100.0,
                    newton_rtol: 1e-8,
                };
                let dir = work.join(format!("{body_name}-axisym-L{level}"));
                let c = run_axisym(&run, &dir)?;
                eprintln!(
                    "{body_name} axisym level {level}: {} steps, {} DOF, {:.1} CPU-s",
                    c.curve.len(),
                    c.dofs,
                    c.cpu_s
                );
                curves.push(curve_row(
                    format!("axisymmetric FreeFEM level {level}"),
                    Some(c.dofs),
                    c.cpu_s,
                    c.curve,
                ));
            }
        }
        for &level in &a.levels {
            let label = format!("cone s={} {body_name} {level}", a.slope);
            let mut plan = plan_job_for_surface(
                |half, n| cone_height_field(a.slope, half, n),
                1e-3,
                0.0,
                body,
                level,
                a.force_target,
                label.clone(),
            );
            if a.kinematics == Kinematics::Finite {
                let job = &mut plan.input;
                job.control.kinematics = Kinematics::Finite;
                job.control.mesh_bands =
                    tribo::fe::bands::bands_needed(job.control.depth_max_m, job.mesh.h_fine_m);
                job.hull_planes = Some(pyramid_planes(
                    a.slope,
                    PYRAMID_FACETS,
                    tribo::fe::prepare::HULL_SMOOTHING_PER_H_FINE * job.mesh.h_fine_m,
                ));
            }
            let m = &plan.input.mesh;
            eprintln!(
                "{label}: h_fine {:.4} mm, grading {}, block {:.2} mm, field {} points over ±{:.3} mm, depth limit {:.3} mm",
                m.h_fine_m * 1e3,
                m.grading,
                m.half_width_m * 1e3,
                plan.hf_n,
                plan.hf_half_width_m * 1e3,
                plan.input.control.depth_max_m * 1e3
            );
            if a.plan_only {
                continue;
            }
            let mut depth_mm = plan.input.control.depth_max_m * 1e3;
            if !a.no_dolfinx {
                let dir = work.join(format!("{body_name}-{level}-{}", a.solver));
                let out = run_job_blocking(backend.as_ref(), &plan.input, &dir)?;
                if let Some(last) = out.steps.last() {
                    depth_mm = last.depth_m * 1e3;
                }
                eprintln!(
                    "  {}: {} steps, {} DOF, {:.0} CPU-s",
                    a.solver,
                    out.steps.len(),
                    out.dofs,
                    out.solver_cpu_s
                );
                curves.push(curve_row(
                    format!(
                        "{level} ({}, 3-D, {}, the route's mesh{})",
                        a.solver,
                        a.kinematics.as_str(),
                        if plan.input.control.mesh_bands > 1 {
                            format!(", {} bands", plan.input.control.mesh_bands)
                        } else {
                            String::new()
                        }
                    ),
                    Some(out.dofs),
                    out.solver_cpu_s,
                    out.curve_mm(),
                ));
            }
            if a.ccx {
                let model = Indent3dModel::for_job(&plan.input, CcxKinematics::Small, depth_mm);
                let r1 = model.indenter_half_width_mm.max(4.0 * m.h_fine_m * 1e3);
                let indenter = faceted_cone(a.slope, 0.25 * m.h_fine_m * 1e3, r1, 64);
                let dir = work.join(format!("{body_name}-{level}-ccx"));
                let r = run_3d_blocking(&plan.input, &indenter, &model, &dir)?;
                eprintln!(
                    "  ccx: completed {}, {} increments, {:.0} CPU-s",
                    r.completed, r.increments, r.cpu_s
                );
                curves.push(curve_row(
                    format!("{level} (CalculiX C3D10, the route's mesh, faceted cone)"),
                    None,
                    r.cpu_s,
                    r.curve,
                ));
            }
        }
        let reference = match a.kinematics {
            Kinematics::Small => "axisymmetric FreeFEM",
            Kinematics::Finite => "axisymmetric CalculiX",
        };
        if let Some(pos) = curves.iter().rposition(|c| c.what.starts_with(reference)) {
            let (ra, rf) = (curves[pos].approach_um.clone(), curves[pos].force_n.clone());
            for c in &mut curves {
                c.approach_err = rel(&c.approach_um, &ra);
                c.force_err = rel(&c.force_n, &rf);
                let fmt = |v: &[(f64, Option<f64>)]| {
                    v.iter()
                        .map(|(_, e)| {
                            e.map_or("–".to_string(), |e| format!("{:+.1} %", 100.0 * e))
                        })
                        .collect::<Vec<_>>()
                        .join(" / ")
                };
                eprintln!(
                    "  {body_name} {}: Δz at 1/10/30/100 N {}; F at 2/5/10/20/50 µm {}",
                    c.what,
                    fmt(&c.approach_err),
                    fmt(&c.force_err)
                );
            }
        }
        rows.push(BodyRow {
            body: body_name.to_string(),
            slope: a.slope,
            curves,
        });
    }
    if a.plan_only {
        return Ok(());
    }
    let reference_name = match a.kinematics {
        Kinematics::Small => "axisymmetric FreeFEM (small strain)",
        Kinematics::Finite => "axisymmetric CalculiX (finite strain)",
    };
    let out = serde_json::json!({
        "what": format!("rigid sharp cone H = s·rho, {} strain: the 3-D decks on the route's vertex-job meshes against the last level of the {reference_name} ladder", a.kinematics.as_str()),
        "command": std::env::args().collect::<Vec<_>>().join(" "),
        "rows": rows,
    });
    if let Some(p) = a.out.parent() {
        std::fs::create_dir_all(p)?;
    }
    tribo::util::atomic_write_json(&a.out, &out)?;
    eprintln!("wrote {}", a.out.display());
    Ok(())
}
