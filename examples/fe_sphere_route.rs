//! The sphere route users take (`[particle] kind = "sphere"`, planned by
//! [`tribo::fe::sphere::sphere_job_plan`]) against the small-strain
//! reference of `fe_reference` (results/reference/sphere-R1mm-small.json)
//! and, for finite strain, the CalculiX NLGEOM reference of
//! `calculix_reference` (per depth, the finest level per material that
//! reached it; the approach at 1–100 N against the small-strain reference):
//! per level, material and kinematics, F at d = 0.01 … 0.2 mm and the
//! approach at F = 1, 10, 30, 100 N, their errors against the reference of
//! the same kinematics, mesh facts (h_fine, grading, block) and CPU.
//!
//! ```sh
//! cargo run --release --example fe_sphere_route -- [--solver dolfinx]
//!     [--levels draft,standard] [--materials copper,steel]
//!     [--kinematics small,finite]
//!     [--reference results/reference/sphere-R1mm-small.json,results/reference/sphere-R1mm-small-steel.json]
//!     [--ccx results/reference/sphere-R1mm-calculix.json]
//!     [--out results/reference/sphere-R1mm-route.json] [--work DIR]
//! ```

use clap::Parser;
use serde::Serialize;
use std::path::PathBuf;
use tribo::fe::backend::run_job_blocking;
use tribo::fe::job::{Kinematics, Material};
use tribo::fe::levels::AccuracyLevel;
use tribo::fe::prepare::sphere_job_plan;
use tribo::fe::reference::{depth_at_force_mm, local_fit_force_at_depth};

#[derive(Parser)]
struct Args {
    /// Solver backend (freefem, dolfinx).
    #[arg(long, default_value = "dolfinx")]
    solver: String,
    /// Levels, comma-separated.
    #[arg(long, default_value = "draft,standard", value_delimiter = ',')]
    levels: Vec<AccuracyLevel>,
    /// Materials, comma-separated (copper, steel).
    #[arg(long, default_value = "copper,steel", value_delimiter = ',')]
    materials: Vec<String>,
    /// Kinematics, comma-separated (small, finite).
    #[arg(long, default_value = "small", value_delimiter = ',')]
    kinematics: Vec<Kinematics>,
    /// Finite-strain reference written by the calculix_reference example.
    #[arg(long, default_value = "results/reference/sphere-R1mm-calculix.json")]
    ccx: PathBuf,
    /// Reference files written by the fe_reference example (comma-separated;
    /// each material is taken from the first file that has it).
    #[arg(
        long,
        default_value = "results/reference/sphere-R1mm-small.json,results/reference/sphere-R1mm-small-steel.json",
        value_delimiter = ','
    )]
    reference: Vec<PathBuf>,
    /// Result file.
    #[arg(long, default_value = "results/reference/sphere-R1mm-route.json")]
    out: PathBuf,
    /// Folder for the job folders.
    #[arg(long)]
    work: Option<PathBuf>,
}

const R_M: f64 = 1e-3;

/// A CalculiX run: (h0 mm, label, (d mm, F N) curve).
type CcxCurve = (f64, String, Vec<(f64, f64)>);

#[derive(Serialize)]
struct Row {
    level: AccuracyLevel,
    material: String,
    kinematics: Kinematics,
    /// What the errors are measured against.
    reference: String,
    h_fine_mm: f64,
    grading: f64,
    half_width_mm: f64,
    depth_max_mm: f64,
    n_steps: usize,
    dofs: usize,
    steps: usize,
    first_step_force_n: Option<f64>,
    cpu_s: f64,
    /// (d mm, F N, reference F N, F/F_ref − 1).
    force: Vec<(f64, Option<f64>, f64, Option<f64>)>,
    /// (F N, approach mm, reference mm, d/d_ref − 1).
    approach: Vec<(f64, Option<f64>, f64, Option<f64>)>,
    curve: Vec<(f64, f64)>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let references = args
        .reference
        .iter()
        .map(|p| {
            let t = std::fs::read_to_string(p)
                .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", p.display()))?;
            let v: serde_json::Value = serde_json::from_str(&t)
                .map_err(|e| anyhow::anyhow!("{} is not a reference file: {e}", p.display()))?;
            Ok((p.display().to_string(), v))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let ccx: Option<serde_json::Value> = std::fs::read_to_string(&args.ccx)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let backend = tribo::fe::run::backend_by_name(&args.solver)?;
    let work = args
        .work
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join("tribo-fe-sphere-route"));
    let mut rows = Vec::new();
    for name in &args.materials {
        let material = match name.as_str() {
            "copper" => Material::copper(),
            "steel" => Material::steel_16mncr5(),
            other => anyhow::bail!("unknown material {other:?}: use copper or steel"),
        };
        let found = references.iter().find_map(|(file, v)| {
            v["references"]
                .as_array()
                .and_then(|a| a.iter().find(|r| r["material"] == name.as_str()))
                .map(|r| (file.clone(), r))
        });
        let ref_file = found.as_ref().map(|f| f.0.clone()).unwrap_or_default();
        let refm = found.map(|f| f.1);
        if refm.is_none() {
            eprintln!("note: no {name} in the reference files: F and approach are reported without errors");
        }
        let table = |key: &str| -> Vec<(f64, f64)> {
            let probes: &[f64] = if key == "force_at_depth" {
                &[0.01, 0.02, 0.05, 0.1, 0.2]
            } else {
                &[1.0, 10.0, 30.0, 100.0]
            };
            match refm {
                Some(r) => r[key]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|p| Some((p[0].as_f64()?, p[1]["value"].as_f64()?)))
                    .collect(),
                None => probes.iter().map(|&p| (p, f64::NAN)).collect(),
            }
        };
        let small_force = table("force_at_depth");
        let small_approach = table("depth_at_force");
        // finite strain: per probe depth, the finest CalculiX NLGEOM run of
        // this material that reached it
        let ccx_runs: Vec<CcxCurve> = ccx
            .as_ref()
            .and_then(|c| c["runs"].as_array())
            .into_iter()
            .flatten()
            .filter(|r| {
                r["model"]["kinematics"] == "finite"
                    && r["model"]["label"]
                        .as_str()
                        .is_some_and(|l| l.starts_with(name.as_str()))
            })
            .map(|r| {
                let curve = r["curve"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|p| Some((p[0].as_f64()?, p[1].as_f64()?)))
                    .collect();
                (
                    r["model"]["h0_mm"].as_f64().unwrap_or(f64::INFINITY),
                    r["model"]["label"].as_str().unwrap_or("").to_string(),
                    curve,
                )
            })
            .collect();
        let ccx_force_at = |d: f64| -> Option<(String, f64)> {
            ccx_runs
                .iter()
                .filter_map(|(h0, label, c)| {
                    Some((*h0, label, tribo::fe::calculix::force_at(c, d)?))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(_, label, f)| (label.clone(), f))
        };
        for &kinematics in &args.kinematics {
            let (ref_name, ref_force, ref_approach) = match kinematics {
                Kinematics::Small => (
                    format!("small-strain axisymmetric ({ref_file})"),
                    small_force.clone(),
                    small_approach.clone(),
                ),
                Kinematics::Finite => {
                    let probed: Vec<(f64, String, f64)> = small_force
                        .iter()
                        .filter_map(|&(d, _)| ccx_force_at(d).map(|(l, f)| (d, l, f)))
                        .collect();
                    if probed.is_empty() {
                        anyhow::bail!(
                            "no finite-strain {name} run in {}: run the calculix_reference example",
                            args.ccx.display()
                        );
                    }
                    let mut labels: Vec<&str> = probed.iter().map(|p| p.1.as_str()).collect();
                    labels.dedup();
                    // The approach at 1–100 N (d/R < 0.02, where the finite- and
                    // small-strain decks differ by < 1 %) is measured against the
                    // small-strain axisymmetric reference: CalculiX's first
                    // increment (d/800) and its contact resolution do not reach
                    // the 1 N depth.
                    (
                        format!(
                            "force: CalculiX NLGEOM {}; approach: small-strain axisymmetric ({})",
                            labels.join(", "),
                            ref_file
                        ),
                        probed.into_iter().map(|(d, _, f)| (d, f)).collect(),
                        small_approach.clone(),
                    )
                }
            };
            for &level in &args.levels {
                let mut plan = sphere_job_plan(
                    R_M,
                    material,
                    level,
                    5000.0,
                    &format!("route {level} {name} {}", kinematics.as_str()),
                );
                plan.input.control.kinematics = kinematics;
                let dir = work.join(format!("{level}-{name}-{}", kinematics.as_str()));
                let out = run_job_blocking(backend.as_ref(), &plan.input, &dir)?;
                let curve: Vec<(f64, f64)> = out.curve_mm();
                let force = ref_force
                    .iter()
                    .map(|&(d, fr)| {
                        let f = local_fit_force_at_depth(&curve, d);
                        (d, f, fr, f.map(|f| f / fr - 1.0))
                    })
                    .collect();
                let approach = ref_approach
                    .iter()
                    .map(|&(f, dr)| {
                        let d = depth_at_force_mm(&curve, f);
                        (f, d, dr, d.map(|d| d / dr - 1.0))
                    })
                    .collect();
                let m = &plan.input.mesh;
                let row = Row {
                    level,
                    material: name.clone(),
                    kinematics,
                    reference: ref_name.clone(),
                    h_fine_mm: m.h_fine_m * 1e3,
                    grading: m.grading,
                    half_width_mm: m.half_width_m * 1e3,
                    depth_max_mm: plan.input.control.depth_max_m * 1e3,
                    n_steps: plan.input.control.n_steps,
                    dofs: out.dofs,
                    steps: out.steps.len(),
                    first_step_force_n: out.steps.first().map(|s| s.force_n),
                    cpu_s: out.solver_cpu_s,
                    force,
                    approach,
                    curve,
                };
                eprintln!(
                    "{level} {name} {}: h_fine {:.4} mm, {} DOF, {} steps (first {:?} N), {:.1} CPU-s; vs {}",
                    kinematics.as_str(),
                    row.h_fine_mm, row.dofs, row.steps, row.first_step_force_n, row.cpu_s, row.reference
                );
                for (d, _, _, e) in &row.force {
                    eprintln!("  F(d = {d} mm): {:+.2} %", e.unwrap_or(f64::NAN) * 100.0);
                }
                for (f, _, _, e) in &row.approach {
                    eprintln!(
                        "  approach(F = {f} N): {:+.2} %",
                        e.unwrap_or(f64::NAN) * 100.0
                    );
                }
                rows.push(row);
                if let Some(p) = args.out.parent() {
                    std::fs::create_dir_all(p)?;
                }
                tribo::util::atomic_write_json(&args.out, &rows)?;
            }
        }
    }
    eprintln!("wrote {}", args.out.display());
    Ok(())
}
