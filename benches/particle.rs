//! Particle-stage benchmark: support-orientation search on the example
//! particle and on an 81 920-triangle ellipsoid, interpolation-weight
//! queries per second (random r with and without a facet hint, and a slowly
//! rotating r with the hint), h_p queries, and the FE height-field ray casts.
//! Prints figures; run `cargo bench --bench particle`.

use nalgebra::{Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::time::Instant;
use tribo::orient::SphericalTriangulation;
use tribo::particle::lower_surface_height_field;
use tribo::particle::shapes::ellipsoid_mesh;
use tribo::particle::support::{support_orientations_with, SupportOptions};
use tribo::particle::Particle;

fn time<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t0 = Instant::now();
    let v = f();
    (v, t0.elapsed().as_secs_f64())
}

fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n: f64 = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

fn main() {
    let example = Particle::builtin_example();
    let (v, t) = ellipsoid_mesh([3e-3, 2e-3, 1e-3], 6);
    let (ellipsoid, _) = Particle::from_indexed("ellipsoid", Path::new("ellipsoid"), v, t).unwrap();
    println!("== support-orientation search ==");
    for (name, p) in [("example", &example), ("ellipsoid-81920", &ellipsoid)] {
        for (label, opt) in [
            ("default", SupportOptions::default()),
            (
                "sampling 20k",
                SupportOptions {
                    exhaustive_max_vertices: 0,
                    ..Default::default()
                },
            ),
            (
                "sampling 5k",
                SupportOptions {
                    n_samples: 5_000,
                    exhaustive_max_vertices: 0,
                    ..Default::default()
                },
            ),
            (
                "sampling 80k",
                SupportOptions {
                    n_samples: 80_000,
                    exhaustive_max_vertices: 0,
                    ..Default::default()
                },
            ),
        ] {
            let ((s, st), dt) = time(|| support_orientations_with(p, 0, &opt));
            println!(
                "{name:<16} {label:<13} {:>4} triangles: {:>3} orientations (max {}, min {}, saddle {}), morse {}, {}: {:8.1} ms",
                p.triangles.len(),
                s.orientations.len(),
                s.n_max,
                s.n_min,
                s.n_saddle,
                s.morse,
                if st.exhaustive { "exhaustive" } else { "sampling  " },
                dt * 1e3
            );
        }
    }
    println!("== interpolation weights (example particle's support set) ==");
    let set = support_orientations_with(&example, 0, &SupportOptions::default()).0;
    let r: Vec<Vector3<f64>> = set.orientations.iter().map(|o| o.r_body).collect();
    let tri = SphericalTriangulation::new(&r).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 2_000_000;
    let queries: Vec<Vector3<f64>> = (0..n).map(|_| random_unit(&mut rng)).collect();
    let mut acc = 0.0;
    let (_, dt) = time(|| {
        for q in &queries {
            let mut hint = 0;
            acc += tri.weights(q, &mut hint)[0].1;
        }
    });
    println!(
        "random r, no hint (walk from facet 0): {:6.2} M queries/s ({} facets)",
        n as f64 / dt / 1e6,
        tri.n_facets()
    );
    let (_, dt) = time(|| {
        let mut hint = 0;
        for q in &queries {
            acc += tri.weights(q, &mut hint)[0].1;
        }
    });
    println!(
        "random r, previous facet as hint:     {:6.2} M queries/s",
        n as f64 / dt / 1e6
    );
    let step = Rotation3::from_scaled_axis(Vector3::new(0.003, 0.002, 0.001));
    let mut q = Vector3::new(0.3, 0.4, 0.5).normalize();
    let slow: Vec<Vector3<f64>> = (0..n)
        .map(|_| {
            q = step * q;
            q
        })
        .collect();
    let (_, dt) = time(|| {
        let mut hint = 0;
        for q in &slow {
            acc += tri.weights(q, &mut hint)[0].1;
        }
    });
    println!(
        "rotating r (3.7 mrad/step), hint:     {:6.2} M queries/s",
        n as f64 / dt / 1e6
    );
    println!("== h_p queries ==");
    for (name, p) in [("example", &example), ("ellipsoid-81920", &ellipsoid)] {
        let hull = p.convex_support().unwrap();
        let m = 200_000;
        let (_, dt) = time(|| {
            let mut hints = [0usize; 2];
            for q in slow.iter().take(m) {
                acc += hull.height_m(q, &mut hints);
            }
        });
        let (_, dt_b) = time(|| {
            for q in slow.iter().take(m / 100) {
                acc += p.height_m(q);
            }
        });
        println!(
            "{name:<16} hull {:>6} vertices: hill climb {:8.3} µs/query, brute force over all vertices {:8.3} µs/query",
            hull.points.len(),
            dt / m as f64 * 1e6,
            dt_b / (m / 100) as f64 * 1e6
        );
    }
    println!("== lower-surface height field (ray casts) ==");
    for (name, p) in [("example", &example), ("ellipsoid-81920", &ellipsoid)] {
        let k = 201;
        let (_, dt) = time(|| lower_surface_height_field(p, &Vector3::z(), 2e-3, k));
        println!(
            "{name:<16} {k}×{k} grid: {:7.1} ms ({:.2} µs/ray incl. BVH build)",
            dt * 1e3,
            dt / (k * k) as f64 * 1e6
        );
    }
    println!("(checksum {acc:.3})");
}
