//! The posed hull as planes (the finite-strain indenter): the planes
//! reproduce the ray-cast height field of a convex particle at every node,
//! the height field is 0 at the lowest point, and a mesh that is not convex
//! gets no planes.

use nalgebra::Vector3;
use std::path::Path;
use tribo::fe::job::HeightField;
use tribo::particle::{lower_surface_height_field, lower_surface_planes, Particle};

/// Largest |H_planes − h| over the nodes the rays hit, m.
fn worst_error_m(hf: &HeightField, planes: &tribo::fe::job::HullPlanes) -> f64 {
    let mut worst = 0.0f64;
    for iy in 0..hf.ny {
        for ix in 0..hf.nx {
            let h = hf.height_m[iy * hf.nx + ix];
            if h < HeightField::MISS_M {
                let (x, y) = (hf.x0_m + ix as f64 * hf.dx_m, hf.y0_m + iy as f64 * hf.dy_m);
                worst = worst.max((planes.height_m(x, y).max(0.0) - h).abs());
            }
        }
    }
    worst
}

fn origin_height_m(hf: &HeightField) -> f64 {
    let ix = (-hf.x0_m / hf.dx_m).round() as usize;
    let iy = (-hf.y0_m / hf.dy_m).round() as usize;
    hf.height_m[iy * hf.nx + ix]
}

#[test]
fn the_example_particle_is_its_hull_planes_in_every_pose() {
    let p = Particle::builtin_example();
    // Two poses whose lowest point is a vertex and an edge on the grid's
    // centre node (where a ray can slip between triangles), then a spread.
    let mut rs = vec![
        Vector3::new(
            -0.6020519013220827,
            0.7824481709982074,
            -0.15908603903556393,
        ),
        Vector3::new(
            -0.8680704250224863,
            -0.4962782542770952,
            -0.01271343906889803,
        ),
    ];
    for i in 0..40 {
        let t = i as f64 + 0.5;
        let z = 1.0 - 2.0 * t / 40.0;
        let phi = t * 2.399_963;
        let s = (1.0 - z * z).sqrt();
        rs.push(Vector3::new(s * phi.cos(), s * phi.sin(), z));
    }
    for r in &rs {
        let hf = lower_surface_height_field(&p, r, 2.5e-3, 201);
        let h0 = origin_height_m(&hf);
        assert!(
            h0 < 1e-11,
            "r = {r:?}: the lowest point is at height {h0:e} m, not 0"
        );
        let planes = lower_surface_planes(&p, r, &hf, 1e-7)
            .unwrap_or_else(|| panic!("r = {r:?}: a convex particle has hull planes"));
        let faces = p.convex_support().unwrap().faces.len();
        assert!(
            planes.planes.len() < faces,
            "{} planes of {faces} hull faces",
            planes.planes.len()
        );
        let w = worst_error_m(&hf, &planes);
        assert!(
            w <= 1e-12,
            "r = {r:?}: planes differ from the height field by {w:e} m"
        );
        assert_eq!(planes.smoothing_m, 1e-7);
    }
}

#[test]
fn a_mesh_that_is_not_convex_gets_no_planes_where_its_dent_faces_down() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/shape/l-shape.stl");
    let (p, _) = Particle::load(&path).unwrap();
    let mut refused = 0;
    for (x, y, z) in [
        (1.0, 0.0, 0.0),
        (-1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, -1.0, 0.0),
        (0.0, 0.0, 1.0),
        (0.0, 0.0, -1.0),
        (1.0, 1.0, 0.3),
        (-1.0, -1.0, 0.3),
        (1.0, -1.0, -0.3),
        (-1.0, 1.0, -0.3),
    ] {
        let r = Vector3::new(x, y, z).normalize();
        let hf = lower_surface_height_field(&p, &r, p.size_m(), 101);
        match lower_surface_planes(&p, &r, &hf, 1e-7) {
            Some(planes) => assert!(worst_error_m(&hf, &planes) <= 1e-9 * p.size_m()),
            None => refused += 1,
        }
    }
    assert!(
        refused > 0,
        "the L-shape's notch is seen from below in some pose"
    );
    assert!(
        refused < 10,
        "the L-shape is convex from below in some pose"
    );
}
