//! Helpers shared by the backend cross-validation and accuracy-ladder
//! tests: the smooth curve fit that the validation record recommends for comparing
//! curves (raw values jump when a ring of nodes enters contact).

use nalgebra::{DMatrix, DVector};
use tribo::fe::job::StepRecord;

/// Least-squares cubic in ln F vs ln d through the steps with F, d > 0.
/// Returns F(d), N (d in m). Panics with fewer than 5 usable steps.
#[allow(dead_code)]
pub fn loglog_cubic_fit(steps: &[StepRecord]) -> impl Fn(f64) -> f64 {
    let pts: Vec<(f64, f64)> = steps
        .iter()
        .filter(|s| s.force_n > 0.0 && s.depth_m > 0.0)
        .map(|s| (s.depth_m.ln(), s.force_n.ln()))
        .collect();
    assert!(pts.len() >= 5, "too few steps to fit: {}", pts.len());
    let (x0, x1) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    let (c, h) = (0.5 * (x0 + x1), 0.5 * (x1 - x0));
    let a = DMatrix::from_fn(pts.len(), 4, |i, k| ((pts[i].0 - c) / h).powi(k as i32));
    let b = DVector::from_iterator(pts.len(), pts.iter().map(|p| p.1));
    let coef = a.svd(true, true).solve(&b, 1e-12).expect("least squares");
    move |d: f64| {
        let t = (d.ln() - c) / h;
        (coef[0] + t * (coef[1] + t * (coef[2] + t * coef[3]))).exp()
    }
}

/// Vertical displacement (m) of an elastic half-space on the axis of a
/// point load `force_n`, at depth `z_m` (Boussinesq):
/// `u_z = F(1+ν)(3−2ν) / (2πE z)`.
#[allow(dead_code)]
pub fn boussinesq_axis_displacement_m(force_n: f64, e_pa: f64, nu: f64, z_m: f64) -> f64 {
    force_n * (1.0 + nu) * (3.0 - 2.0 * nu) / (2.0 * std::f64::consts::PI * e_pa * z_m)
}

/// Hertz's force for a block of depth `depth_m` with a fixed base: the
/// half-space would move by `u_T` (Boussinesq, [`boussinesq_axis_displacement_m`])
/// at the base depth, which the fixed base suppresses, so the block
/// indented by d carries the half-space force at d + u_T(F):
/// `F = F_Hertz(d + u_T(F))`, solved by fixed-point iteration. N.
#[allow(dead_code)]
pub fn hertz_force_fixed_base_n(
    e_pa: f64,
    nu: f64,
    radius_m: f64,
    depth_m: f64,
    block_depth_m: f64,
) -> f64 {
    let mut f = tribo::fe::sphere::hertz_force_eq(e_pa, nu, radius_m, depth_m);
    for _ in 0..50 {
        let u = boussinesq_axis_displacement_m(f, e_pa, nu, block_depth_m);
        f = tribo::fe::sphere::hertz_force_eq(e_pa, nu, radius_m, depth_m + u);
    }
    f
}

/// One solver process at a time in a test binary (2-core machine).
#[allow(dead_code)]
pub static SOLVER: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The load control of the reference jobs: force target 5 kN (never
/// reached, the depth `depth_max_m` ends them), `n_steps` planned steps.
#[allow(dead_code)]
pub fn control(depth_max_m: f64, n_steps: usize) -> tribo::fe::job::Control {
    tribo::fe::job::Control {
        force_target_n: 5000.0,
        depth_max_m,
        n_steps,
        penalty_factor: tribo::fe::levels::PENALTY_FACTOR,
        newton_rtol: 1e-6,
        max_newton_its: 30,
        max_cutbacks: 6,
        kinematics: Default::default(),
        first_step_m: 0.0,
        max_step_per_depth: 0.0,
        mesh_bands: 0,
    }
}

/// A job from its parts.
#[allow(dead_code)]
pub fn job_input(
    material: tribo::fe::job::Material,
    mesh: tribo::fe::job::MeshSpec,
    control: tribo::fe::job::Control,
    hf: tribo::fe::job::HeightField,
    label: &str,
) -> tribo::fe::backend::JobInput {
    tribo::fe::backend::JobInput {
        material,
        mesh,
        control,
        height_field: hf,
        hull_planes: None,
        label: label.into(),
    }
}

/// A block as deep as it is half wide (`half_width_m`), graded from
/// `h0_m` at the contact with `grading` up to `h_max_m` (m).
#[allow(dead_code)]
pub fn cube_block(
    half_width_m: f64,
    h0_m: f64,
    grading: f64,
    h_max_m: f64,
) -> tribo::fe::job::MeshSpec {
    tribo::fe::job::MeshSpec {
        half_width_m,
        depth_m: half_width_m,
        h_fine_m: h0_m,
        grading,
        h_max_m,
        cover_cells: 0,
    }
}

/// Runs `j` with `backend` in a fresh temp folder named `<prefix><label>-…`
/// (holding [`SOLVER`]) and prints its size, timings and steps. Panics if
/// the job does not run.
#[allow(dead_code)]
pub fn run_logged(
    backend: &dyn tribo::fe::backend::Backend,
    j: &tribo::fe::backend::JobInput,
    prefix: &str,
) -> tribo::fe::backend::JobOutput {
    let _guard = SOLVER.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::Builder::new()
        .prefix(&format!("{prefix}{}-", j.label))
        .tempdir()
        .unwrap();
    let out = tribo::fe::backend::run_job_blocking(backend, j, dir.path())
        .unwrap_or_else(|e| panic!("job {} did not run: {e}", j.label));
    eprintln!(
        "{}: {} DOFs, {} steps, wall {:.1} s, cpu {:.1} s, timings {}",
        j.label,
        out.dofs,
        out.steps.len(),
        out.solver_wall_s,
        out.solver_cpu_s,
        out.timings
    );
    for s in &out.steps {
        eprintln!(
            "  d = {:.5} mm  F = {:9.3} N  A = {:.5} mm²  its {}  cuts {}",
            s.depth_m * 1e3,
            s.force_n,
            s.area_m2 * 1e6,
            s.newton_its,
            s.cutbacks
        );
    }
    out
}

/// Asserts that the force of `steps` rises strictly from step to step
/// (and the first is above 0).
#[allow(dead_code)]
pub fn assert_force_increasing(steps: &[StepRecord]) {
    let mut last_f = 0.0;
    for s in steps {
        assert!(
            s.force_n > last_f,
            "force not increasing at d = {}",
            s.depth_m
        );
        last_f = s.force_n;
    }
}

/// Asserts that a copper (σ0 = 314 MPa) sphere job of radius `r_m`
/// completed with a monotone force curve and a mean pressure F/(2πRd) of
/// 2.6–3.6 σ0 (Tabor's fully plastic band) at d ≥ 0.05 R.
#[allow(dead_code)]
pub fn assert_copper_in_tabor_band(cu: &tribo::fe::backend::JobOutput, r_m: f64) {
    assert!(
        matches!(cu.status, tribo::fe::backend::JobStatus::Completed { .. }),
        "{:?}",
        cu.status
    );
    assert_force_increasing(&cu.steps);
    for s in &cu.steps {
        let ratio = tribo::fe::sphere::tabor_pressure_ratio(s.force_n, r_m, s.depth_m, 314e6);
        eprintln!(
            "copper: d/R = {:.3}, F/(2πRd σ0) = {ratio:.3}",
            s.depth_m / r_m
        );
        if s.depth_m >= 0.05 * r_m - 1e-12 {
            assert!(
                (2.6..=3.6).contains(&ratio),
                "F/(2πRd σ0) = {ratio} at d = {}",
                s.depth_m
            );
        }
    }
}
