//! Reference problems for the FreeFEM backend, run through the `Backend`
//! trait exactly as the pipeline runs them (docs/model.md §1.2): Hertz for an
//! elastic block, Tabor's fully plastic mean pressure for copper, steel
//! stiffer than copper, a flat punch with sharp edges.
//!
//! dolfinx, the default backend, runs the same reference problems in the
//! test suite (`tests/fe_dolfinx.rs`) and both backends are cross-checked
//! on the example particle's hard cases (`tests/fe_hard_cases.rs`), so the
//! FreeFEM solver runs here are ignored tests (10–60 s each):
//! `cargo test --release --test fe_freefem -- --ignored --test-threads=1`

mod fe_cross_common;

use fe_cross_common::{
    assert_copper_in_tabor_band, assert_force_increasing, control, cube_block, job_input,
    run_logged,
};
use tribo::fe::backend::freefem::FreeFem;
use tribo::fe::backend::{Backend, JobOutput, JobStatus, StopReason};
use tribo::fe::job::{Control, HeightField, Material, MeshSpec};
use tribo::fe::sphere::{
    flat_punch_height_field, hertz_force_eq, log_cubic_fit_force, sphere_height_field,
};

const R_M: f64 = 1e-3;

fn run(
    material: Material,
    mesh: MeshSpec,
    control: Control,
    hf: HeightField,
    label: &str,
) -> JobOutput {
    let job = job_input(material, mesh, control, hf, label);
    run_logged(&FreeFem::default(), &job, "tribo-ff-")
}

/// A block for the sphere at depths up to ~0.1 R: graded from h0.
fn sphere_mesh(h0_m: f64, grading: f64, half_width_m: f64, h_max_m: f64) -> MeshSpec {
    cube_block(half_width_m, h0_m, grading, h_max_m)
}

#[test]
fn backend_reports_its_version() {
    let v = FreeFem::default()
        .version()
        .expect("FreeFEM and gmsh installed");
    assert!(v.contains("FreeFem++ 4."), "{v}");
    assert!(v.contains("gmsh 4."), "{v}");
}

/// Elastic rigid sphere R = 1 mm to d = 0.01 mm (a = 0.1 mm ≈ 7 h0, block
/// 30 a): Hertz within 5 % where the contact spans ≥ 4 elements.
#[test]
#[ignore] // FreeFEM solver run: cargo test --release --test fe_freefem -- --ignored --test-threads=1
fn elastic_sphere_follows_hertz() {
    let m = Material::Elastic {
        e_pa: 110e9,
        nu: 0.3,
    };
    let out = run(
        m,
        sphere_mesh(1.5e-5, 0.35, 3e-3, 5e-4),
        control(1e-5, 3),
        sphere_height_field(R_M, 0.3e-3, 121),
        "hertz",
    );
    assert_eq!(
        out.status,
        JobStatus::Completed {
            reason: StopReason::DepthLimit
        }
    );
    assert!(out.steps.len() >= 3, "{} steps", out.steps.len());
    assert!((out.steps.last().unwrap().depth_m - 1e-5).abs() < 1e-12);
    for s in &out.steps {
        let a = (R_M * s.depth_m).sqrt();
        let f_h = hertz_force_eq(110e9, 0.3, R_M, s.depth_m);
        let err = s.force_n / f_h - 1.0;
        eprintln!(
            "Hertz: d = {:.2e} m, a/h0 = {:.1}, F/F_H − 1 = {err:+.4}",
            s.depth_m,
            a / 1.5e-5
        );
        if a >= 4.0 * 1.5e-5 {
            assert!(err.abs() < 0.05, "Hertz error {err} at d = {}", s.depth_m);
        }
    }
}

/// Copper (perfect plasticity) to d = 0.1 R: mean pressure F/(2πRd) of
/// 2.6–3.6 σ0 at d ≥ 0.05 R, and a monotone curve.
#[test]
#[ignore] // FreeFEM solver run: cargo test --release --test fe_freefem -- --ignored --test-threads=1
fn copper_sphere_reaches_the_fully_plastic_pressure_and_steel_is_stiffer() {
    let mesh = sphere_mesh(4e-5, 0.45, 2.5e-3, 6e-4);
    let hf = sphere_height_field(R_M, 0.6e-3, 121);
    let cu = run(
        Material::copper(),
        mesh,
        control(1e-4, 5),
        hf.clone(),
        "cu-sphere",
    );
    assert_copper_in_tabor_band(&cu, R_M);
    let st = run(
        Material::steel_16mncr5(),
        mesh,
        control(1e-4, 5),
        hf,
        "st-sphere",
    );
    assert!(
        matches!(st.status, JobStatus::Completed { .. }),
        "{:?}",
        st.status
    );
    let fit = |o: &JobOutput, d: f64| {
        let c: Vec<(f64, f64)> = o.steps.iter().map(|s| (s.depth_m, s.force_n)).collect();
        log_cubic_fit_force(&c, d).expect("depth inside the curve")
    };
    for d in [0.02e-3, 0.05e-3, 0.1e-3] {
        let (fc, fs) = (fit(&cu, d), fit(&st, d));
        eprintln!("d = {d:.1e} m: copper {fc:.1} N, steel {fs:.1} N");
        assert!(fs > 1.5 * fc, "steel {fs} N vs copper {fc} N at d = {d}");
    }
}

/// Flat square punch (half-side 0.2 mm, vertical walls) into copper: the
/// edge singularity must not break the stepping (no failed step, no
/// cut-back storm); the curve is monotone and its mean pressure over the
/// face stays below the fully plastic bound of a coarse mesh.
#[test]
#[ignore] // FreeFEM solver run: cargo test --release --test fe_freefem -- --ignored --test-threads=1
fn flat_punch_finishes_with_a_monotone_curve() {
    let hf = flat_punch_height_field(0.2e-3, 0.4e-3, 81);
    let mesh = MeshSpec {
        half_width_m: 1.2e-3,
        depth_m: 1.2e-3,
        h_fine_m: 2.5e-5,
        grading: 0.2,
        h_max_m: 3e-4,
        cover_cells: 0,
    };
    let out = run(Material::copper(), mesh, control(1e-5, 5), hf, "punch");
    assert_eq!(
        out.status,
        JobStatus::Completed {
            reason: StopReason::DepthLimit
        },
        "the punch job must not fail"
    );
    assert!(out.steps.len() >= 5, "{} steps", out.steps.len());
    assert_force_increasing(&out.steps);
    let last_f = out.steps.last().unwrap().force_n;
    // the face is pressed: most of it in contact (the P2 surface cannot
    // follow the edge kink within one element, so not all of it)
    let a_last = out.steps.last().unwrap().area_m2;
    assert!(
        a_last > 0.5 * 0.16e-6 && a_last < 1.1 * 0.16e-6,
        "area {a_last} m²"
    );
    // elastic start: a rigid flat punch gives F ≈ 2 a_eq E* d (a_eq of the
    // equal-area circle), softer once the edges yield
    let s1 = out.steps[0];
    let a_eq = (0.16e-6 / std::f64::consts::PI).sqrt();
    let f_el = 2.0 * a_eq * 110e9 / 0.91 * s1.depth_m;
    assert!(
        s1.force_n < 1.25 * f_el && s1.force_n > 0.6 * f_el,
        "F1 = {} vs {f_el}",
        s1.force_n
    );
    // fully plastic bound of a square punch ≈ 3.3 σ0 (Shield); coarse
    // P2 meshes overestimate limit loads by 10–20 %
    let p = last_f / 0.16e-6 / 314e6;
    assert!(p > 1.0 && p < 4.2, "mean pressure {p} σ0");
}

/// Mesh convergence for copper, sphere to d = 0.1 R: three meshes refined
/// by 1.5 in h0 and grading; the smooth fits (ln F over ln d) change less
/// from the middle to the finest mesh than from the coarsest to the middle
/// (compared at d = 0.06–0.1 mm, where the contact radius spans ≥ 3.5
/// elements of the coarsest mesh; below that the coarse meshes scatter).
#[test]
#[ignore] // FreeFEM solver run: cargo test --release --test fe_freefem -- --ignored --test-threads=1
fn copper_sphere_converges_under_mesh_refinement() {
    let hf = sphere_height_field(R_M, 0.6e-3, 161);
    let mut fits: Vec<Vec<f64>> = Vec::new();
    for (k, (h0, g)) in [(1.0e-4, 0.675), (6.67e-5, 0.45), (4.44e-5, 0.3)]
        .into_iter()
        .enumerate()
    {
        let out = run(
            Material::copper(),
            sphere_mesh(h0, g, 2.7e-3, 9e-4),
            control(1e-4, 6),
            hf.clone(),
            &format!("conv{k}"),
        );
        assert!(
            matches!(out.status, JobStatus::Completed { .. }),
            "{:?}",
            out.status
        );
        let curve: Vec<(f64, f64)> = out.steps.iter().map(|s| (s.depth_m, s.force_n)).collect();
        fits.push(
            [0.06e-3, 0.08e-3, 0.1e-3]
                .iter()
                .map(|&d| log_cubic_fit_force(&curve, d).expect("depth inside the curve"))
                .collect(),
        );
    }
    let change = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x / y - 1.0).abs())
            .fold(0.0, f64::max)
    };
    let c1 = change(&fits[0], &fits[1]);
    let c2 = change(&fits[1], &fits[2]);
    eprintln!("fits {fits:?}: change coarse→mid {c1:.4}, mid→fine {c2:.4}");
    assert!(c2 < c1, "refinement does not converge: {c1} then {c2}");
    assert!(c2 < 0.05, "mid→fine change {c2} too large");
}

/// A job that cannot converge (two Newton iterations, one halving allowed,
/// tolerance 1e-12) ends as a `failed` result naming the depth, not as a
/// crash, and keeps whatever steps converged before.
#[test]
fn unconvergeable_job_is_reported_as_failed() {
    let mut c = control(1e-4, 4);
    c.max_newton_its = 2;
    c.max_cutbacks = 1;
    c.newton_rtol = 1e-12;
    let out = run(
        Material::copper(),
        sphere_mesh(1e-4, 0.6, 1.5e-3, 5e-4),
        c,
        sphere_height_field(R_M, 0.6e-3, 61),
        "fail",
    );
    match &out.status {
        JobStatus::Failed { reason } => {
            assert!(reason.contains("d = "), "reason names the depth: {reason}")
        }
        other => panic!("expected a failed job, got {other:?}"),
    }
    assert!(out.steps.len() < 8);
}

/// The draft level as the pipeline uses it: a blunt indenter (sphere
/// R = 3 mm) pressed to the 5 kN force target into copper and steel, mesh
/// and control from `levels` with the Tabor contact radius. Each job must
/// stop at the force target without a failed step (its CPU time is printed;
/// speed is measured by the ladder and the batch figures, not asserted).
#[test]
#[ignore] // FreeFEM solver run: cargo test --release --test fe_freefem -- --ignored --test-threads=1
fn draft_level_reaches_the_5kn_force_target() {
    use tribo::fe::levels::{
        expected_contact_radius_m, mesh_and_control, AccuracyLevel, ShapeHint,
    };
    for material in [Material::copper(), Material::steel_16mncr5()] {
        let a = expected_contact_radius_m(&material, 5000.0, ShapeHint::Unknown);
        // depth at which Tabor's F = 3σ·2πRd reaches 5 kN, with margin
        let d_max = 1.6 * 5000.0
            / (3.0
                * tribo::fe::levels::tabor_flow_stress_pa(&material)
                * 2.0
                * std::f64::consts::PI
                * 3e-3);
        let (mesh, control) = mesh_and_control(AccuracyLevel::Draft, &material, a, d_max, 5000.0);
        let hf = sphere_height_field(3e-3, 1.3 * a, 161);
        let out = run(material, mesh, control, hf, "draft5kn");
        assert_eq!(
            out.status,
            JobStatus::Completed {
                reason: StopReason::ForceTarget
            }
        );
        assert!(out.steps.last().unwrap().force_n >= 5000.0);
        let cutbacks: usize = out.steps.iter().map(|s| s.cutbacks).sum();
        assert_eq!(cutbacks, 0, "{} cut-backs", cutbacks);
        println!(
            "draft {material:?}: {} steps, {:.1} s CPU",
            out.steps.len(),
            out.solver_cpu_s
        );
    }
}
