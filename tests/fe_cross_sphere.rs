//! Cross-validation of the two FE backends (docs/model.md §1.2, §4): the same rigid
//! sphere job (R = 1 mm, CI-sized coarse mesh) through FreeFEM and dolfinx
//! via the `Backend` trait, for copper (perfect plasticity), 16MnCr5
//! (Johnson–Cook) and an elastic block (Hertz).
//!
//! Both backends mesh the same `block.geo` with gmsh (the same mesh), and
//! the decks implement the same discretisation (P2, 4-point J2 return map,
//! 7-point penalty contact), so the curves must agree far more closely
//! than the mesh error: the smooth fits (a cubic in ln F vs ln d)
//! within 2 % and the raw forces at equal depths within 1 %. A wrong
//! hardening law, a sign error in the tangent, a mis-scaled penalty or a
//! wrong unit in either deck breaks this by far more. Agreement alone
//! cannot catch an error common to both, so the physics is checked too:
//! Hertz for the elastic block, Tabor's pressure band for copper.
//!
//! Both solvers run one after the other (one solver process at a time):
//! `cargo test --release --test fe_cross_sphere -- --ignored --test-threads=1`

mod fe_cross_common;

use fe_cross_common::{
    hertz_force_fixed_base_n, job_input as sphere_job, loglog_cubic_fit, SOLVER,
};
use tribo::fe::backend::dolfinx::Dolfinx;
use tribo::fe::backend::freefem::FreeFem;
use tribo::fe::backend::{run_job_blocking, Backend, JobInput, JobOutput, JobStatus};
use tribo::fe::job::{Control, Material, MeshSpec, StepRecord};
use tribo::fe::sphere::{hertz_force_eq, sphere_height_field, tabor_pressure_ratio};

const R_M: f64 = 1e-3;

fn run(backend: &dyn Backend, j: &JobInput) -> JobOutput {
    let _guard = SOLVER.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::Builder::new()
        .prefix(&format!("tribo-x-{}-{}-", backend.name(), j.label))
        .tempdir()
        .unwrap();
    let out = run_job_blocking(backend, j, dir.path())
        .unwrap_or_else(|e| panic!("{} job {} did not run: {e}", backend.name(), j.label));
    eprintln!(
        "{} {}: {} DOFs, {} steps, {} Newton its, wall {:.1} s, cpu {:.1} s",
        backend.name(),
        j.label,
        out.dofs,
        out.steps.len(),
        out.steps.iter().map(|s| s.newton_its).sum::<usize>(),
        out.solver_wall_s,
        out.solver_cpu_s
    );
    assert!(
        matches!(out.status, JobStatus::Completed { .. }),
        "{} {}: {:?}",
        backend.name(),
        j.label,
        out.status
    );
    out
}

fn both(j: &JobInput) -> (JobOutput, JobOutput) {
    let ff = run(&FreeFem::default(), j);
    let dx = run(&Dolfinx::default(), j);
    assert_eq!(ff.dofs, dx.dofs, "the backends must solve on the same mesh");
    (ff, dx)
}

/// Compares two curves: smooth fits at 6 depths over the upper 80 % of the
/// common range (|rel| ≤ `fit_tol`) and raw forces at equal depths
/// (|rel| ≤ `raw_tol`). Returns the largest fit difference.
fn assert_curves_agree(
    label: &str,
    ff: &[StepRecord],
    dx: &[StepRecord],
    fit_tol: f64,
    raw_tol: f64,
) -> f64 {
    let f_ff = loglog_cubic_fit(ff);
    let f_dx = loglog_cubic_fit(dx);
    let d_hi = ff.last().unwrap().depth_m.min(dx.last().unwrap().depth_m);
    let mut worst: f64 = 0.0;
    eprintln!("{label}: d/mm   F_freefem/N   F_dolfinx/N   rel (fits)");
    for k in 0..6 {
        let d = d_hi * (0.2 + 0.8 * k as f64 / 5.0);
        let (a, b) = (f_ff(d), f_dx(d));
        let rel = b / a - 1.0;
        worst = worst.max(rel.abs());
        eprintln!("{label}: {:.5}  {a:12.4}  {b:12.4}  {rel:+.2e}", d * 1e3);
        assert!(
            rel.abs() <= fit_tol,
            "{label}: fits differ by {rel:+.3e} at d = {d:e} m"
        );
    }
    let mut n_equal = 0;
    for s in ff {
        if let Some(t) = dx
            .iter()
            .find(|t| (t.depth_m - s.depth_m).abs() <= 1e-9 * s.depth_m)
        {
            let rel = t.force_n / s.force_n - 1.0;
            assert!(
                rel.abs() <= raw_tol,
                "{label}: raw forces differ by {rel:+.3e} at d = {:e} m",
                s.depth_m
            );
            n_equal += 1;
        }
    }
    assert!(n_equal >= 3, "{label}: only {n_equal} common depths");
    worst
}

fn coarse_plastic(material: Material, label: &str) -> JobInput {
    sphere_job(
        material,
        MeshSpec {
            half_width_m: 1.5e-3,
            depth_m: 1.5e-3,
            h_fine_m: 2e-5,
            grading: 0.3,
            h_max_m: 3e-4,
            cover_cells: 0,
        },
        Control {
            force_target_n: 5000.0,
            depth_max_m: 3e-5,
            n_steps: 10,
            penalty_factor: tribo::fe::levels::PENALTY_FACTOR,
            newton_rtol: 1e-6,
            max_newton_its: 30,
            max_cutbacks: 6,
            kinematics: Default::default(),
            first_step_m: 0.0,
            max_step_per_depth: 0.0,
            mesh_bands: 0,
        },
        sphere_height_field(R_M, 0.6e-3, 121),
        label,
    )
}

/// Copper and steel, d ≤ 0.03 R: the two backends agree; copper's mean
/// pressure is in Tabor's band at the last depth, steel is stiffer.
#[test]
#[ignore] // ~8 min: cargo test --release --test fe_cross_sphere -- --ignored --test-threads=1
fn copper_and_steel_curves_agree_between_backends() {
    let (cu_ff, cu_dx) = both(&coarse_plastic(Material::copper(), "cu"));
    let w_cu = assert_curves_agree("copper", &cu_ff.steps, &cu_dx.steps, 0.02, 0.01);
    let (st_ff, st_dx) = both(&coarse_plastic(Material::steel_16mncr5(), "steel"));
    let w_st = assert_curves_agree("steel", &st_ff.steps, &st_dx.steps, 0.02, 0.01);
    eprintln!("largest fit difference: copper {w_cu:.2e}, steel {w_st:.2e}");
    for out in [&cu_ff, &cu_dx] {
        let s = out.steps.last().unwrap();
        let ratio = tabor_pressure_ratio(s.force_n, R_M, s.depth_m, 314e6);
        assert!((2.6..=3.6).contains(&ratio), "copper F/(2πRd σ0) = {ratio}");
    }
    for (c, s) in cu_dx.steps.iter().zip(&st_dx.steps) {
        assert!(
            s.force_n > 1.5 * c.force_n,
            "steel not stiffer at d = {}",
            c.depth_m
        );
    }
}

/// Elastic block (E = 110 GPa): both backends within 5 % of Hertz where the
/// contact spans ≥ 4 elements (1.5 % with the fixed base of the block
/// accounted for), and within 1 % of each other.
#[test]
#[ignore] // ~3 min: cargo test --release --test fe_cross_sphere -- --ignored --test-threads=1
fn elastic_sphere_matches_hertz_in_both_backends() {
    let (e, nu, h0) = (110e9, 0.3, 1.5e-5);
    let j = sphere_job(
        Material::Elastic { e_pa: e, nu },
        MeshSpec {
            half_width_m: 3e-3,
            depth_m: 3e-3,
            h_fine_m: h0,
            grading: 0.35,
            h_max_m: 5e-4,
            cover_cells: 0,
        },
        Control {
            force_target_n: 5000.0,
            depth_max_m: 1e-5,
            n_steps: 3,
            penalty_factor: tribo::fe::levels::PENALTY_FACTOR,
            newton_rtol: 1e-6,
            max_newton_its: 30,
            kinematics: Default::default(),
            max_cutbacks: 6,
            first_step_m: 0.0,
            max_step_per_depth: 0.0,
            mesh_bands: 0,
        },
        sphere_height_field(R_M, 0.3e-3, 121),
        "hertz",
    );
    let (ff, dx) = both(&j);
    assert_eq!(ff.steps.len(), dx.steps.len());
    for (a, b) in ff.steps.iter().zip(&dx.steps) {
        let f_h = hertz_force_eq(e, nu, R_M, a.depth_m);
        let (ea, eb) = (a.force_n / f_h - 1.0, b.force_n / f_h - 1.0);
        let ratio = (R_M * a.depth_m).sqrt() / h0;
        eprintln!(
            "Hertz: d = {:.2e} m, a/h0 = {ratio:.1}: freefem {ea:+.4}, dolfinx {eb:+.4}",
            a.depth_m
        );
        assert!((b.force_n / a.force_n - 1.0).abs() < 0.01);
        if ratio >= 4.0 {
            assert!(
                ea.abs() < 0.05 && eb.abs() < 0.05,
                "Hertz errors {ea}, {eb}"
            );
        }
    }
}

/// The fit itself: exact for a power law, and it smooths a ±2 % ripple.
#[test]
fn loglog_fit_reproduces_a_power_law_and_smooths_ripple() {
    let steps: Vec<StepRecord> = (1..=10)
        .map(|k| {
            let d = k as f64 * 1e-6;
            StepRecord {
                depth_m: d,
                force_n: 3.0e7 * d.powf(1.5) * (1.0 + 0.02 * if k % 2 == 0 { 1.0 } else { -1.0 }),
                area_m2: 0.0,
                newton_its: 1,
                cutbacks: 0,
            }
        })
        .collect();
    let f = loglog_cubic_fit(&steps);
    for d in [2e-6, 5e-6, 9e-6] {
        let rel = f(d) / (3.0e7 * f64::powf(d, 1.5)) - 1.0;
        assert!(rel.abs() < 0.015, "fit error {rel} at {d}");
    }
}

/// The fixed-base Hertz reference: Hertz for a deep block, and for the
/// 3 mm block at d = 10 µm the base suppresses u_T ≈ 2.4 % of d (≈ +3.6 % force).
#[test]
fn fixed_base_hertz_is_hertz_for_a_deep_block_and_stiffer_for_a_shallow_one() {
    let (e, nu, d) = (110e9, 0.3, 1e-5);
    let f_h = hertz_force_eq(e, nu, R_M, d);
    let deep = hertz_force_fixed_base_n(e, nu, R_M, d, 1e3);
    assert!((deep / f_h - 1.0).abs() < 1e-6, "{deep} vs {f_h}");
    let shallow = hertz_force_fixed_base_n(e, nu, R_M, d, 3e-3);
    let u = fe_cross_common::boussinesq_axis_displacement_m(shallow, e, nu, 3e-3);
    assert!(
        (shallow / hertz_force_eq(e, nu, R_M, d + u) - 1.0).abs() < 1e-12,
        "not a fixed point"
    );
    assert!(
        (0.030..0.045).contains(&(shallow / f_h - 1.0)),
        "{}",
        shallow / f_h - 1.0
    );
}
