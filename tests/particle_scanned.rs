//! Scanned grains: persistence simplification of the support orientations
//! (docs/model.md §1.1, docs/validation/scanned-grains.md), the large-input
//! convex hull, and the shape checks of non-convex and multi-body meshes.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use tribo::orient::hull::quickhull_large;
use tribo::orient::{angle_between, convex_hull_indexed};
use tribo::particle::shapes::{box_mesh, geodesic_star_mesh};
use tribo::particle::support::{
    exhaustive_critical_points, support_orientations_with, CriticalKind, OrientationSet,
    Persistence, SupportOptions,
};
use tribo::particle::{Particle, ParticleError};

/// Deterministic value in [−1, 1] from a direction.
fn hash_noise(u: &Vector3<f64>) -> f64 {
    let mut x = u.x.to_bits() ^ u.y.to_bits().rotate_left(21) ^ u.z.to_bits().rotate_left(42);
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51afd7ed558ccd);
    x ^= x >> 33;
    (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

fn noisy_sphere(freq: u32, noise: f64) -> Particle {
    let (v, t) = geodesic_star_mesh(freq, |u| 1.5e-3 * (1.0 + noise * hash_noise(u)));
    Particle::from_indexed("noisy", Path::new("noisy"), v, t)
        .unwrap()
        .0
}

fn noisy_ellipsoid(freq: u32) -> Particle {
    let (v, t) = geodesic_star_mesh(freq, |u| {
        let e = Vector3::new(u.x / 2.4e-3, u.y / 1.7e-3, u.z / 1.1e-3).norm();
        (1.0 + 0.002 * hash_noise(u)) / e
    });
    Particle::from_indexed("rock", Path::new("rock"), v, t)
        .unwrap()
        .0
}

/// Antipodal closure, kinds and the Morse relation on the sphere.
fn check_consistent(s: &OrientationSet) {
    assert_eq!(s.orientations.len() % 2, 0);
    for pair in s.orientations.chunks(2) {
        assert!(angle_between(&pair[0].r_body, &-pair[1].r_body) < 1e-12);
        assert_eq!(pair[0].kind, pair[1].kind);
    }
    assert_eq!(
        s.morse, 2,
        "{} max {} min {} saddle",
        s.n_max, s.n_min, s.n_saddle
    );
    assert_eq!(s.n_max as i64 - s.n_saddle as i64 + s.n_min as i64, 2);
}

/// A 0.2 %-noisy sphere of 18 000 triangles has thousands of grid critical
/// points; the default simplification leaves a consistent set within the
/// budget, and a tight budget is obeyed with the pairs merged in order of
/// persistence.
#[test]
fn noisy_sphere_within_budget_and_consistent() {
    let p = noisy_sphere(30, 0.002);
    let (s, st) = support_orientations_with(&p, 0, &SupportOptions::default());
    let simp = &st.simplification;
    assert!(simp.before.iter().sum::<usize>() > 500, "{:?}", simp.before);
    assert!(s.orientations.len() / 2 <= SupportOptions::DEFAULT_MAX_PAIRS);
    check_consistent(&s);
    // Projective-plane relation on the grid classes: #max − #saddle + #min = 1.
    let [mx, mn, sd] = simp.after;
    assert_eq!(mx as i64 - sd as i64 + mn as i64, 1, "{:?}", simp.after);
    // Nothing with persistence above the threshold was merged.
    assert!(simp.largest_cancelled_m <= simp.effective_threshold_m);
    for budget in [3, 10] {
        let opt = SupportOptions {
            persistence: Persistence::Metres(0.0),
            max_pairs: budget,
            ..SupportOptions::default()
        };
        let (s, st) = support_orientations_with(&p, 0, &opt);
        check_consistent(&s);
        assert!(
            s.orientations.len() / 2 <= budget,
            "{budget}: {}",
            s.orientations.len()
        );
        assert!(st.simplification.budget_bound);
        let c = &st.simplification.cancelled;
        assert!(c
            .windows(2)
            .all(|w| w[0].persistence_m <= w[1].persistence_m));
    }
}

/// A noisy ellipsoid reduces to its 2/2/2 (max along the long axis, saddle
/// along the middle one, min along the short one).
#[test]
fn noisy_ellipsoid_reduces_to_its_axes() {
    let p = noisy_ellipsoid(30);
    let (s, _) = support_orientations_with(&p, 0, &SupportOptions::default());
    check_consistent(&s);
    assert_eq!((s.n_max, s.n_saddle, s.n_min), (2, 2, 2));
    for o in &s.orientations {
        let axis = match o.kind {
            CriticalKind::Max => Vector3::x(),
            CriticalKind::Saddle => Vector3::y(),
            _ => Vector3::z(),
        };
        let a = angle_between(&o.r_body, &axis).min(angle_between(&o.r_body, &-axis));
        assert!(a < 0.1, "{:?} at {} rad from its axis", o.kind, a);
    }
}

/// Cube and box keep their exact critical sets (4 max, 3 min, 6 saddle
/// pairs) at the default threshold and at a 1 % threshold (their pairs
/// persist over tens of % of h_p; a 1 % threshold only merges grid
/// artefacts of their ties).
#[test]
fn cube_and_box_keep_their_exact_critical_set() {
    for edges in [[2e-3; 3], [3e-3, 2e-3, 1e-3]] {
        let (v, t) = box_mesh(edges);
        let p = Particle::from_indexed("box", Path::new("box"), v, t)
            .unwrap()
            .0;
        let exact = exhaustive_critical_points(&p.convex_support().unwrap());
        for pers in [Persistence::DEFAULT, Persistence::FractionOfHeight(0.01)] {
            let opt = SupportOptions {
                persistence: pers,
                ..SupportOptions::default()
            };
            let (s, st) = support_orientations_with(&p, 0, &opt);
            // Only grid artefacts of the symmetric shape may be merged.
            assert!(st.exhaustive, "{pers}: {:?}", st.simplification.after);
            check_consistent(&s);
            assert_eq!((s.n_max, s.n_min, s.n_saddle), (8, 6, 12), "{pers}");
            assert_eq!(s.orientations.len(), 2 * exact.len());
            for (r, k) in &exact {
                assert!(s
                    .orientations
                    .iter()
                    .any(|o| o.kind == *k && angle_between(&o.r_body, r) < 1e-9));
            }
        }
    }
}

/// The example particle's set at the default options is the shipped
/// library's: the same 50 orientations (25 pairs, 100 FE jobs), kinds and
/// h_p.
#[test]
fn example_orientation_set_is_the_shipped_librarys() {
    let p = Particle::builtin_example();
    let (s, st) = support_orientations_with(&p, 0, &SupportOptions::default());
    assert!(st.simplification.cancelled.is_empty());
    let lib: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("results/example-particle/library.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let lo = lib["orientations"].as_array().unwrap();
    assert_eq!(s.orientations.len(), 50);
    assert_eq!(lo.len(), 50);
    for (o, l) in s.orientations.iter().zip(lo) {
        let r = l["r_body"].as_array().unwrap();
        let r = Vector3::new(
            r[0].as_f64().unwrap(),
            r[1].as_f64().unwrap(),
            r[2].as_f64().unwrap(),
        );
        assert!(angle_between(&o.r_body, &r) < 1e-12, "{} vs {r}", o.r_body);
        assert_eq!(serde_json::to_value(o.kind).unwrap(), l["kind"]);
        assert!((o.h_p_m - l["h_p_m"].as_f64().unwrap()).abs() < 1e-15);
    }
}

/// Simplifying the example by persistence keeps Morse 2 and antipodal
/// pairs at every threshold, and the count falls monotonically to the
/// minimal 2/2/2 of the projective plane's 1/1/1.
#[test]
fn example_simplification_stays_morse_consistent() {
    let p = Particle::builtin_example();
    let mut last = usize::MAX;
    for pct in [0.001, 0.05, 0.1, 0.5, 1.0, 5.0, 50.0] {
        let opt = SupportOptions {
            persistence: Persistence::FractionOfHeight(pct / 100.0),
            ..SupportOptions::default()
        };
        let (s, st) = support_orientations_with(&p, 0, &opt);
        check_consistent(&s);
        let [mx, mn, sd] = st.simplification.after;
        assert_eq!(mx as i64 - sd as i64 + mn as i64, 1);
        assert!(s.orientations.len() <= last, "{pct} %");
        last = s.orientations.len();
    }
    assert_eq!(last, 6);
}

#[test]
fn persistence_parses_units_and_refuses_bad_values() {
    assert_eq!(Persistence::parse("auto").unwrap(), Persistence::Auto);
    assert_eq!(
        Persistence::parse("0.5%").unwrap(),
        Persistence::FractionOfHeight(0.005)
    );
    match Persistence::parse("5um").unwrap() {
        Persistence::Metres(m) => assert!((m - 5e-6).abs() < 1e-18),
        other => panic!("{other:?}"),
    }
    match Persistence::parse("0.01mm").unwrap() {
        Persistence::Metres(m) => assert!((m - 1e-5).abs() < 1e-18),
        other => panic!("{other:?}"),
    }
    for bad in ["5", "-1%", "80%", "abc%", "1m"] {
        let e = Persistence::parse(bad).unwrap_err();
        assert!(e.contains(bad), "{e}");
    }
}

/// The large-input hull gives the same vertex set and volume as parry's on
/// points in a ball plus points on its sphere.
#[test]
fn large_hull_matches_parry() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut pts = Vec::new();
    while pts.len() < 6000 {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n: f64 = v.norm();
        if n <= 1.0 {
            pts.push(if pts.len() % 3 == 0 { v / n } else { v } * 1e-3);
        }
    }
    let ours = quickhull_large(&pts).unwrap();
    let theirs = convex_hull_indexed(&pts).unwrap();
    let verts = |t: &[[u32; 3]]| {
        let mut v: Vec<u32> = t.iter().flatten().copied().collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    assert_eq!(verts(&ours), verts(&theirs));
    let c = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let vol = |t: &[[u32; 3]]| -> f64 {
        t.iter()
            .map(|f| {
                let [a, b, d] = f.map(|i| pts[i as usize] - c);
                (a.dot(&b.cross(&d)) / 6.0).abs()
            })
            .sum()
    };
    assert!((vol(&ours) / vol(&theirs) - 1.0).abs() < 1e-12);
    // Outward: every hull face has all points on its inner side.
    for f in &ours {
        let [a, b, d] = f.map(|i| pts[i as usize]);
        let n = (b - a).cross(&(d - a));
        assert!(pts.iter().all(|p| n.dot(&(p - a)) <= 1e-15));
    }
}

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/shape")
        .join(name)
}

#[test]
fn two_bodies_are_refused_unless_on_hull() {
    let path = fixture("two-bodies.stl");
    let (p, _) = Particle::load(&path).unwrap();
    let r = p.shape_report().unwrap();
    assert_eq!(r.body_volumes_m3.len(), 2);
    assert!((r.body_volumes_m3[0] - 8e-9).abs() < 1e-15);
    let e = p
        .clone()
        .checked_shape(&path, false, "--on-hull")
        .unwrap_err();
    assert!(matches!(e, ParticleError::NotOneConvexBody { .. }));
    let msg = e.to_string();
    assert!(
        msg.contains("2 bodies") && msg.contains("two-bodies.stl") && msg.contains("--on-hull"),
        "{msg}"
    );
    let (h, w) = p.checked_shape(&path, true, "--on-hull").unwrap();
    assert_eq!(w.len(), 1);
    // Hull of two 2 mm cubes 1 mm apart: a 5 × 2 × 2 mm box.
    assert!((h.volume_m3() - 20e-9).abs() < 1e-15, "{}", h.volume_m3());
    assert_eq!(h.shape_report().unwrap().body_volumes_m3.len(), 1);
}

#[test]
fn strongly_non_convex_is_refused_mildly_non_convex_warned() {
    let path = fixture("l-shape.stl");
    let (p, _) = Particle::load(&path).unwrap();
    let r = p.shape_report().unwrap();
    assert!((r.mesh_volume_m3 - 6e-9).abs() < 1e-15 && (r.hull_volume_m3 - 7e-9).abs() < 1e-15);
    let msg = p
        .checked_shape(&path, false, "--on-hull")
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("14.29 % less") && msg.contains("1 body"),
        "{msg}"
    );
    let path = fixture("notched.stl");
    let (p, _) = Particle::load(&path).unwrap();
    let (q, w) = p.clone().checked_shape(&path, false, "--on-hull").unwrap();
    assert_eq!(q, p);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].contains("2.50 % less"), "{}", w[0]);
    // Convex meshes pass silently, also the fine noisy sphere of a scan.
    let (v, t) = box_mesh([2e-3; 3]);
    let cube = Particle::from_indexed("cube", Path::new("cube"), v, t)
        .unwrap()
        .0;
    assert!(cube
        .checked_shape(Path::new("cube"), false, "--on-hull")
        .unwrap()
        .1
        .is_empty());
    let scan = noisy_sphere(30, 0.002);
    assert!(scan
        .checked_shape(Path::new("scan"), false, "--on-hull")
        .unwrap()
        .1
        .is_empty());
}

/// Height fields from the shared body-frame BVH (rays rotated, used above
/// `LARGE_MESH_TRIANGLES`) equal the per-orientation build (mesh rotated)
/// to round-off, on the example and on a noisy sphere, in several
/// orientations.
#[test]
fn shared_bvh_height_field_equals_the_rotated_mesh_one() {
    use tribo::particle::lower_surface_height_field_with as field;
    for p in [Particle::builtin_example(), noisy_sphere(12, 0.002)] {
        for r in [
            Vector3::z(),
            Vector3::new(0.3, -0.5, 0.8).normalize(),
            -Vector3::x(),
        ] {
            let a = field(&p, &r, 0.8e-3, 41, false);
            let b = field(&p, &r, 0.8e-3, 41, true);
            let worst = a
                .height_m
                .iter()
                .zip(&b.height_m)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1e-12, "{}: {r}: {worst}", p.name);
            assert!(a.height_m.iter().any(|&h| h > 0.0 && h < 1.0));
        }
    }
}
