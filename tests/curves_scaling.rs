//! Grain size by similarity (docs/model.md §5.2) on analytic libraries
//! (labelled analytic, never FE): the analytic contact model (Hertz blended
//! with a Tabor cap, curves::analytic) has no length scale either, so the
//! library of a box scaled by s, built from scratch on the force grid s²·F_j,
//! must equal the scale-1 library seen through `CurveTable::scaled(s)`, in
//! both interpolation modes (the exact height scales with the hull), at
//! random orientations: h*(F), F_load(h) and its slope, Δz2*(F), h*(0),
//! the extension flags and the table's height range. At s = 1 the scaled
//! view is bit-identical to the plain table.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use std::path::Path;
use tribo::curves::analytic::{self, AnalyticSupport};
use tribo::curves::eval::{similarity_scaling_eq52, CurveTable, InterpolationMode};
use tribo::curves::CurveLibrary;
use tribo::particle::{shapes, Particle};

/// A 2 × 3 × 4.5 mm box scaled by `s`, and an analytic library on its hull
/// heights at the 6 face normals and 8 corner diagonals, local radii × s,
/// on the force grid × s².
fn box_case(s: f64) -> (Particle, CurveLibrary) {
    let (v, t) = shapes::box_mesh([2.0e-3 * s, 3.0e-3 * s, 4.5e-3 * s]);
    let (p, _) = Particle::from_indexed("box", Path::new("box"), v, t).unwrap();
    let mut dirs = Vec::new();
    for axis in 0..3 {
        for sign in [1.0, -1.0] {
            let mut e = Vector3::zeros();
            e[axis] = sign;
            dirs.push(e);
        }
    }
    for sx in [1.0, -1.0] {
        for sy in [1.0, -1.0] {
            for sz in [1.0, -1.0] {
                dirs.push(Vector3::new(sx, sy, sz).normalize());
            }
        }
    }
    let supports: Vec<AnalyticSupport> = dirs
        .iter()
        .enumerate()
        .map(|(i, r)| AnalyticSupport {
            r_body: *r,
            kind: "extra".into(),
            h_p_m: p.height_m(r),
            radius_bottom_m: s * 0.4e-3 * (1.0 + (i % 4) as f64),
            radius_top_m: s * 0.5e-3 * (1.0 + (i % 3) as f64),
        })
        .collect();
    let grid: Vec<f64> = analytic::default_force_grid_n()
        .iter()
        .map(|f| f * s * s)
        .collect();
    let lib =
        analytic::library_from_supports(&supports, &grid, "box 2 x 3 x 4.5 mm", &p.hash).unwrap();
    (p, lib)
}

fn table(p: &Particle, lib: &CurveLibrary, mode: InterpolationMode) -> CurveTable {
    CurveTable::with_mode(lib, "box", mode, Some(p.convex_support().unwrap())).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn scaled_view_equals_the_library_of_the_scaled_grain_in_both_modes() {
    let (p1, lib1) = box_case(1.0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    for s in [0.05, 0.5, 3.0] {
        let (ps, libs) = box_case(s);
        for mode in InterpolationMode::ALL {
            let t1 = table(&p1, &lib1, mode);
            let ts = table(&ps, &libs, mode);
            let view = t1.scaled(s);
            assert!(rel(view.min_h0_m(), ts.min_h0_m()) < 1e-12, "{mode} s={s}");
            assert!(rel(view.max_h0_m(), ts.max_h0_m()) < 1e-12, "{mode} s={s}");
            for (a, b) in view.force_grid_n().iter().zip(ts.force_grid_n()) {
                assert!(rel(*a, *b) < 1e-12 || *b == 0.0);
            }
            for _ in 0..40 {
                let r = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                if r.norm() < 0.1 {
                    continue;
                }
                let (mut h1, mut h2) = (0, 0);
                let a = view.curve_at(&r, &mut h1);
                let b = ts.curve_at(&r, &mut h2);
                assert_eq!(a.scale(), s);
                assert!(rel(a.h0_m(), b.h0_m()) < 1e-12, "{mode} s={s} h0");
                let f_top = *ts.force_grid_n().last().unwrap();
                for frac in [1e-6, 1e-3, 0.02, 0.3, 0.99, 1.5] {
                    let f = frac * f_top;
                    let (ha, ea) = a.h_star_m(f);
                    let (hb, eb) = b.h_star_m(f);
                    // The depth inversion of the analytic model is a bisection
                    // (1e-12 relative in d); heights agree to that.
                    assert!((ha - hb).abs() < 1e-9 * b.h0_m(), "{mode} s={s} F={f}");
                    assert_eq!(ea, eb, "extension flag at F = {f}");
                    let (da, db) = (a.dz2_m(f), b.dz2_m(f));
                    assert!(rel(da.dz2_m, db.dz2_m) < 1e-7, "{mode} s={s} dz2 F={f}");
                    assert_eq!(da.extrapolated, db.extrapolated);
                    // F_load at the scaled grain's h*(F) is F again, and
                    // equals the scaled grain's own inversion.
                    let (mut sa, mut sb) = (0, 0);
                    let fa = a.force_load_n(hb, &mut sa);
                    let fb = b.force_load_n(hb, &mut sb);
                    assert!(rel(fa.force_n, fb.force_n) < 1e-6, "{mode} s={s} F={f}");
                    assert!(rel(fa.force_n, f) < 1e-6, "{mode} s={s} F={f}");
                    assert!(
                        rel(fa.dforce_dgap_n_per_m, fb.dforce_dgap_n_per_m) < 1e-5,
                        "{mode} s={s} slope at F={f}"
                    );
                }
            }
        }
    }
}

#[test]
fn unit_scale_is_bit_identical_and_the_law_is_f_s_of_delta() {
    let (p1, lib1) = box_case(1.0);
    for mode in InterpolationMode::ALL {
        let t = table(&p1, &lib1, mode);
        let v = t.scaled(1.0);
        let r = Vector3::new(0.3, -0.7, 0.2);
        let (mut h1, mut h2) = (0, 0);
        let (a, b) = (t.curve_at(&r, &mut h1), v.curve_at(&r, &mut h2));
        assert_eq!(a.h0_m().to_bits(), b.h0_m().to_bits());
        for f in [0.0, 0.7, 300.0, 4999.0, 9000.0] {
            assert_eq!(a.h_star_m(f), b.h_star_m(f));
            assert_eq!(a.dz2_m(f), b.dz2_m(f));
            let h = a.h_star_m(f).0;
            let (mut s1, mut s2) = (0, 0);
            assert_eq!(a.force_load_n(h, &mut s1), b.force_load_n(h, &mut s2));
        }
    }
    // F_s(δ) = s²·F₁(δ/s) for the approach δ = h*(0) − h: at s = 0.5 the
    // approach at F is half the scale-1 approach at 4F.
    let t = table(&p1, &lib1, InterpolationMode::Paper);
    let s = 0.5;
    let r = Vector3::new(0.1, 0.2, 0.9);
    let (mut h1, mut h2) = (0, 0);
    let c1 = t.curve_at(&r, &mut h1);
    let cs = t.scaled(s).curve_at(&r, &mut h2);
    for f in [1.0, 50.0, 1000.0] {
        let (f1, len) = similarity_scaling_eq52(f, s);
        assert_eq!(f1, 4.0 * f);
        let d1 = c1.h0_m() - c1.h_star_m(f1).0;
        let ds = cs.h0_m() - cs.h_star_m(f).0;
        assert!(rel(ds, len * d1) < 1e-12);
    }
}
