//! What accuracy costs with the dolfinx backend (docs/model.md §4): the rigid
//! sphere (R = 1 mm) into copper and steel to a 500 N target at every
//! accuracy level of `fe::levels`, sized exactly as `fe::prepare` sizes a
//! particle job (expected contact radius, height-field margin and spacing,
//! geometric depth limit). Prints wall and CPU time per curve, DOFs, steps,
//! and the difference of each level's smooth fit from the fine level's.
//!
//! Slow (the fine level is ~70k DOFs): run alone with
//! `cargo test --release --test fe_dolfinx_levels -- --ignored --nocapture --test-threads=1`

mod fe_cross_common;

use fe_cross_common::loglog_cubic_fit;
use std::time::Instant;
use tribo::fe::backend::dolfinx::Dolfinx;
use tribo::fe::backend::{run_job_blocking, JobInput, JobOutput, JobStatus};
use tribo::fe::job::Material;
use tribo::fe::levels::{expected_contact_radius_m, mesh_and_control, AccuracyLevel, ShapeHint};
use tribo::fe::prepare::{depth_limit_m, HEIGHTFIELD_MARGIN, HEIGHTFIELD_POINTS_PER_H_FINE};
use tribo::fe::sphere::{sphere_height_field, tabor_pressure_ratio};

const R_M: f64 = 1e-3;
const F_TARGET_N: f64 = 500.0;

/// The job `fe::prepare` would build for a sphere at `level`.
fn level_job(material: Material, level: AccuracyLevel, label: &str) -> JobInput {
    let a = expected_contact_radius_m(&material, F_TARGET_N, ShapeHint::Sphere { radius_m: R_M });
    let (mesh0, _) = mesh_and_control(level, &material, a, 1.0, F_TARGET_N);
    let hf_half = HEIGHTFIELD_MARGIN * a;
    let spacing = mesh0.h_fine_m / HEIGHTFIELD_POINTS_PER_H_FINE;
    let mut n = (2.0 * hf_half / spacing).ceil() as usize + 1;
    if n.is_multiple_of(2) {
        n += 1;
    }
    let hf = sphere_height_field(R_M, hf_half, n);
    let (depth_max, _) = depth_limit_m(&hf, std::f64::consts::PI * a * a, 0.4 * R_M);
    let (mesh, control) = mesh_and_control(level, &material, a, depth_max, F_TARGET_N);
    JobInput {
        material,
        mesh,
        control,
        height_field: hf,
        hull_planes: None,
        label: format!("{label}-{level}"),
    }
}

fn run(j: &JobInput) -> (JobOutput, f64) {
    let dir = tempfile::Builder::new()
        .prefix(&format!("tribo-lv-{}-", j.label))
        .tempdir()
        .unwrap();
    let t0 = Instant::now();
    let out = run_job_blocking(&Dolfinx::default(), j, dir.path())
        .unwrap_or_else(|e| panic!("job {} did not run: {e}", j.label));
    let total = t0.elapsed().as_secs_f64();
    assert!(
        matches!(out.status, JobStatus::Completed { .. }),
        "{}: {:?}",
        j.label,
        out.status
    );
    (out, total)
}

#[test]
#[ignore] // ~30 min: cargo test --release --test fe_dolfinx_levels -- --ignored --nocapture --test-threads=1
fn accuracy_levels_cost_and_error_against_the_fine_level() {
    for (material, name, sigma) in [
        (Material::copper(), "copper", 314e6),
        (Material::steel_16mncr5(), "steel", f64::NAN),
    ] {
        let mut runs = Vec::new();
        for level in AccuracyLevel::ALL {
            let j = level_job(material, level, name);
            let (out, total) = run(&j);
            let last = *out.steps.last().unwrap();
            eprintln!(
                "{name} {level}: {} DOFs, {} steps ({} Newton its, {} cuts), F_end = {:.1} N at d = {:.4} mm, solver wall {:.1} s, cpu {:.1} s, job total {:.1} s; timings {}",
                out.dofs,
                out.steps.len(),
                out.steps.iter().map(|s| s.newton_its).sum::<usize>(),
                out.steps.iter().map(|s| s.cutbacks).sum::<usize>(),
                last.force_n,
                last.depth_m * 1e3,
                out.solver_wall_s,
                out.solver_cpu_s,
                total,
                out.timings
            );
            if sigma.is_finite() {
                let ratio = tabor_pressure_ratio(last.force_n, R_M, last.depth_m, sigma);
                eprintln!("{name} {level}: F/(2πRd σ0) at the end = {ratio:.3}");
                assert!((2.6..=3.6).contains(&ratio), "{ratio}");
            }
            runs.push((level, out));
        }
        let fine = loglog_cubic_fit(&runs.last().unwrap().1.steps);
        let d_fine_end = runs.last().unwrap().1.steps.last().unwrap().depth_m;
        for (level, out) in &runs[..runs.len() - 1] {
            let f = loglog_cubic_fit(&out.steps);
            let d_hi = out.steps.last().unwrap().depth_m.min(d_fine_end);
            let d_lo = out.steps[1]
                .depth_m
                .max(runs.last().unwrap().1.steps[1].depth_m);
            let mut worst: f64 = 0.0;
            for k in 0..=8 {
                let d = d_lo * (d_hi / d_lo).powf(k as f64 / 8.0);
                let rel = f(d) / fine(d) - 1.0;
                if rel.abs() > worst.abs() {
                    worst = rel;
                }
            }
            let at_end = f(d_hi) / fine(d_hi) - 1.0;
            eprintln!(
                "{name} {level}: fit vs fine over d ∈ [{:.4}, {:.4}] mm: worst {worst:+.4}, at the end {at_end:+.4}",
                d_lo * 1e3,
                d_hi * 1e3
            );
            assert!(
                worst.abs() < 0.15,
                "{name} {level} differs from fine by {worst}"
            );
        }
    }
}
