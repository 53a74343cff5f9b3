//! The axisymmetric small-strain reference deck ([`tribo::fe::reference`])
//! against what it must reproduce (docs/model.md §1.2): Hertz for an elastic block at
//! small depth, Sneddon for a sharp elastic cone (F ∝ d², the tip resolved), Tabor's fully plastic mean pressure for copper at large
//! depth, and a mesh refinement that moves the copper force by little.
//! Coarse meshes and few steps; about a minute together.
//! Run: `cargo test --release --test fe_reference_axisym -- --test-threads=1`
//! The converged ladder is the example:
//! `cargo run --release --example fe_reference`.

use tribo::fe::job::Material;
use tribo::fe::reference::{
    force_at_depth, geometric_depths_mm, run_axisym, AxisymIndenter, AxisymMesh, AxisymRun,
};
use tribo::fe::sphere::{hertz_force_eq, sneddon_cone_force_n, tabor_pressure_ratio};

fn work(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("tribo-axisym-{name}-"))
        .tempdir()
        .expect("temp dir")
}

/// A 10 × 10 mm block, fine to r = 0.1 mm from `hc_mm` at the axis.
fn elastic_mesh(hc_mm: f64) -> AxisymMesh {
    AxisymMesh {
        radius_mm: 10.0,
        height_mm: 10.0,
        rc_mm: 0.1,
        hc_mm,
        k: 0.04,
        g: 0.3,
        hmax_mm: 1.0,
    }
}

#[test]
fn elastic_sphere_matches_hertz_at_small_depth() {
    let (e, nu) = (110e9, 0.3);
    let run = AxisymRun {
        material: Material::Elastic { e_pa: e, nu },
        indenter: AxisymIndenter::Sphere { radius_mm: 1.0 },
        mesh: elastic_mesh(0.002),
        depths_mm: geometric_depths_mm(2e-4, 2e-3, 5),
        penalty_factor: 100.0,
        newton_rtol: 1e-9,
    };
    let dir = work("hertz");
    let c = run_axisym(&run, dir.path()).expect("elastic reference run");
    assert_eq!(c.curve.len(), 5);
    for d_mm in [1e-3, 2e-3] {
        let f = force_at_depth(&c.curve, d_mm).expect("inside the curve");
        let hz = hertz_force_eq(e, nu, 1e-3, d_mm * 1e-3);
        assert!(
            (f / hz - 1.0).abs() < 0.02,
            "d = {d_mm} mm: F = {f} N vs Hertz {hz} N"
        );
    }
}

#[test]
fn copper_mean_pressure_is_in_the_tabor_band_and_mesh_converges() {
    let mut forces = Vec::new();
    for level in [0, 1] {
        let run = AxisymRun {
            material: Material::copper(),
            indenter: AxisymIndenter::Sphere { radius_mm: 1.0 },
            mesh: AxisymMesh::level(level, 0.8),
            depths_mm: geometric_depths_mm(2e-3, 0.2, 12),
            penalty_factor: 100.0,
            newton_rtol: 1e-8,
        };
        let dir = work("copper");
        let c = run_axisym(&run, dir.path()).expect("copper reference run");
        assert!(c.curve.windows(2).all(|w| w[1].1 > w[0].1), "{:?}", c.curve);
        let f = force_at_depth(&c.curve, 0.2).expect("d = 0.2 mm reached");
        let ratio = tabor_pressure_ratio(f, 1e-3, 0.2e-3, 314e6);
        assert!((2.8..=3.4).contains(&ratio), "F/(2πRdσ0) = {ratio}");
        forces.push(f);
    }
    let change = (forces[1] / forces[0] - 1.0).abs();
    assert!(change < 0.02, "levels 0 → 1 moved F(0.2 mm) by {change}");
}

#[test]
fn elastic_cone_matches_sneddon_and_scales_with_depth_squared() {
    let (e, nu, slope) = (110e9, 0.3, 0.358);
    let run = AxisymRun {
        material: Material::Elastic { e_pa: e, nu },
        indenter: AxisymIndenter::Cone { slope },
        mesh: elastic_mesh(0.0005),
        depths_mm: geometric_depths_mm(2e-4, 4e-3, 6),
        penalty_factor: 100.0,
        newton_rtol: 1e-9,
    };
    let dir = work("sneddon");
    let c = run_axisym(&run, dir.path()).expect("elastic cone reference run");
    assert_eq!(c.curve.len(), 6);
    for d_mm in [1e-3, 4e-3] {
        let f = force_at_depth(&c.curve, d_mm).expect("inside the curve");
        let sn = sneddon_cone_force_n(e, nu, slope, d_mm * 1e-3);
        assert!(
            (f / sn - 1.0).abs() < 0.03,
            "d = {d_mm} mm: F = {f} N vs Sneddon {sn} N"
        );
    }
}

#[test]
fn a_cone_with_a_bad_slope_is_refused_naming_it() {
    let run = AxisymRun {
        material: Material::copper(),
        indenter: AxisymIndenter::Cone { slope: -1.0 },
        mesh: AxisymMesh::level(0, 0.5),
        depths_mm: vec![1e-3],
        penalty_factor: 100.0,
        newton_rtol: 1e-8,
    };
    let dir = work("badcone");
    let e = run_axisym(&run, dir.path()).expect_err("negative slope");
    assert!(e.to_string().contains("cone slope -1"), "{e}");
}
