//! Support orientations (SPEC §1.1) against analytic references.

use nalgebra::{Point3, Vector3};
use std::path::Path;
use tribo::particle::support::{support_orientations, CriticalKind};
use tribo::particle::Particle;

/// Axis-aligned box with edges (a, b, c), m, as 12 outward triangles.
fn box_particle(a: f64, b: f64, c: f64) -> Particle {
    let mut v = Vec::new();
    for k in 0..8 {
        v.push(Point3::new(
            if k & 1 == 1 { a / 2.0 } else { -a / 2.0 },
            if k & 2 == 2 { b / 2.0 } else { -b / 2.0 },
            if k & 4 == 4 { c / 2.0 } else { -c / 2.0 },
        ));
    }
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let mut t = Vec::new();
    for q in quads {
        t.push([q[0], q[1], q[2]]);
        t.push([q[0], q[2], q[3]]);
    }
    Particle::from_indexed("box", Path::new("box"), v, t).unwrap().0
}

#[test]
fn cube_has_6_minima_8_maxima_12_saddles() {
    let a = 2e-3;
    let p = box_particle(a, a, a);
    let s = support_orientations(&p, 0);
    println!("{} {} {} morse {}", s.n_max, s.n_min, s.n_saddle, s.morse);
    for o in &s.orientations { println!("{:?} {:?} {}", o.kind, o.r_body, o.h_p_m / a); }
    assert_eq!((s.n_min, s.n_max, s.n_saddle, s.morse), (6, 8, 12, 2));
}

#[test]
fn scratch_example() {
    let (v, t) = tribo::particle::example::generate_example_mesh();
    let p = Particle::from_indexed("ex", Path::new("ex"), v, t).unwrap().0;
    let (s, st) = tribo::particle::support::support_orientations_with(&p, 0, &Default::default());
    println!("nv {} nt {} max {} min {} saddle {} morse {} hmin {} hmax {} {:?}", p.vertices_body_m.len(), p.triangles.len(), s.n_max, s.n_min, s.n_saddle, s.morse, s.h_min_m, s.h_max_m, st);
}
#[test]
fn scratch_exh() {
    let (v, t) = tribo::particle::example::generate_example_mesh();
    let p = Particle::from_indexed("ex", Path::new("ex"), v, t).unwrap().0;
    let hull = p.convex_support().unwrap();
    let ex = tribo::particle::support::exhaustive_critical_points(&hull);
    let c = |k| ex.iter().filter(|x| x.1 == k).count();
    println!("EXH max {} min {} saddle {}", c(CriticalKind::Max), c(CriticalKind::Min), c(CriticalKind::Saddle));
}
#[test]
fn scratch_write() {
    std::fs::write("meshes/example-particle.stl", tribo::particle::example::example_stl_text()).unwrap();
}
