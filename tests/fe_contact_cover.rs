//! The contact cover of the block mesh (docs/model.md §1.2): the rigid
//! contact set at the resolved depth is sampled, its element size follows
//! the cell budget, and gmsh meshes an edge-like contact finely along its
//! whole length instead of growing the size from the first contact point.

use tribo::fe::backend::freefem::FreeFem;
use tribo::fe::backend::{contact_cover, JobInput};
use tribo::fe::job::{Control, HeightField, Material, MeshSpec};

const H0_M: f64 = 1e-5;
const N: usize = 201;
const HALF_M: f64 = 1e-3;

/// A block under a height field `h(x, y)` on an N×N grid of half-width 1 mm,
/// h_fine 10 µm, grading 0.45, depth limit 0.2 mm (the cover resolves
/// d = 6·h_fine = 60 µm).
fn job(cover_cells: usize, h: impl Fn(f64, f64) -> f64) -> JobInput {
    let d = 2.0 * HALF_M / (N - 1) as f64;
    let mut height = Vec::with_capacity(N * N);
    for j in 0..N {
        for i in 0..N {
            height.push(h(-HALF_M + i as f64 * d, -HALF_M + j as f64 * d));
        }
    }
    JobInput {
        material: Material::PerfectPlastic {
            e_pa: 110e9,
            nu: 0.3,
            sigma0_pa: 314e6,
        },
        mesh: MeshSpec {
            half_width_m: 3e-3,
            depth_m: 3e-3,
            h_fine_m: H0_M,
            grading: 0.45,
            h_max_m: 1e-3,
            cover_cells,
        },
        control: Control {
            force_target_n: 100.0,
            depth_max_m: 2e-4,
            n_steps: 10,
            penalty_factor: 20.0,
            newton_rtol: 1e-5,
            max_newton_its: 30,
            max_cutbacks: 5,
            first_step_m: 0.0,
            max_step_per_depth: 0.25,
            mesh_bands: 0,
            kinematics: Default::default(),
        },
        height_field: HeightField::centred_square(HALF_M, N, height),
        hull_planes: None,
        label: "contact cover test".into(),
    }
}

/// A horizontal edge along x: H = 0.5·|y| (the set H ≤ 60 µm is the strip
/// |y| ≤ 120 µm across the whole grid).
fn ridge(_x: f64, y: f64) -> f64 {
    0.5 * y.abs()
}

#[test]
fn the_cover_samples_the_contact_set_at_the_budgeted_size() {
    let j = job(600, ridge);
    let c = contact_cover(&j);
    let d_cover = 6.0 * H0_M;
    // Strip area ≈ 2 mm × 0.24 mm: more than 600 cells of h_fine, so the
    // size is set by the budget.
    let a = 2e-3 * 2.0 * d_cover / 0.5;
    let want = (a / 600.0).sqrt();
    assert!(
        (c.h_cover_m / want - 1.0).abs() < 0.05,
        "h_cover {} vs {want}",
        c.h_cover_m
    );
    assert!(!c.points_m.is_empty());
    assert!(c.points_m.iter().all(|p| ridge(p[0], p[1]) <= d_cover));
    assert!(c.points_m.iter().all(|p| p[0] != 0.0 || p[1] != 0.0));
    // Every node of the set is within one sub-grid diagonal of a sample.
    let spacing = 2.0 * c.h_cover_m;
    let g = 2.0 * HALF_M / (N - 1) as f64;
    for k in 0..N {
        let (x, y) = (-HALF_M + k as f64 * g, 0.1 * d_cover / 0.5);
        let nearest = c
            .points_m
            .iter()
            .map(|p| ((p[0] - x).powi(2) + (p[1] - y).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest <= spacing * 1.5_f64.sqrt() + g,
            "({x}, {y}): {nearest}"
        );
    }
    // A small set (a steep cone) is meshed at h_fine itself.
    let cone = contact_cover(&job(600, |x, y| 1.5 * x.hypot(y)));
    assert_eq!(cone.h_cover_m, H0_M);
    assert!(!cone.points_m.is_empty());
    // No budget, no cover.
    assert!(contact_cover(&job(0, ridge)).points_m.is_empty());
}

/// The nodes of a gmsh 2.2 ASCII mesh, mm.
fn msh_nodes(text: &str) -> Vec<[f64; 3]> {
    let mut lines = text.lines().skip_while(|l| *l != "$Nodes").skip(1);
    let n: usize = lines.next().unwrap().trim().parse().unwrap();
    lines
        .take(n)
        .map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .skip(1)
                .map(|x| x.parse().unwrap())
                .collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

/// Mean spacing of the top-face nodes near the edge (|y| < 60 µm) with
/// 0.6 < x < 0.9 mm, mm: the length over the node count.
fn edge_spacing_mm(geo: &str, dir: &std::path::Path) -> f64 {
    std::fs::write(dir.join("block.geo"), geo).unwrap();
    let out = std::process::Command::new("gmsh")
        .args(["-3", "-format", "msh22", "block.geo", "-o", "block.msh"])
        .current_dir(dir)
        .output()
        .expect("gmsh (apt-get install gmsh)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let msh = std::fs::read_to_string(dir.join("block.msh")).unwrap();
    let n = msh_nodes(&msh)
        .iter()
        .filter(|p| p[2].abs() < 1e-9 && p[1].abs() < 0.06 && p[0] > 0.6 && p[0] < 0.9)
        .count();
    0.3 / n.max(1) as f64
}

#[test]
fn gmsh_meshes_an_edge_contact_finely_along_its_length() {
    let ff = FreeFem::default();
    let tmp = tempfile::tempdir().unwrap();
    let with = ff.render_geo(&job(600, ridge)).unwrap();
    let without = ff.render_geo(&job(0, ridge)).unwrap();
    assert!(with.contains("Background Field = 5;"));
    assert!(without.contains("Background Field = 2;") && !without.contains("Field[3]"));
    let h_cover_mm = contact_cover(&job(600, ridge)).h_cover_m * 1e3;
    let s_with = edge_spacing_mm(&with, tmp.path());
    let s_without = edge_spacing_mm(&without, tmp.path());
    println!("edge node spacing: {s_with:.4} mm with the cover (h_cover {h_cover_mm:.4} mm), {s_without:.4} mm without");
    // With the cover the nodes along the edge are about h_cover apart;
    // without it the size there is h_fine + 0.45·ρ ≈ 0.35 mm at ρ = 0.75 mm.
    assert!(
        s_with < 2.0 * h_cover_mm,
        "spacing {s_with} mm, h_cover {h_cover_mm} mm"
    );
    assert!(s_without > 5.0 * s_with, "{s_without} vs {s_with}");
}
