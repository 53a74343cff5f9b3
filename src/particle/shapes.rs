//! Reference shapes with known answers (tests, benches, examples): boxes and
//! icosphere-tessellated ellipsoids, as indexed outward-oriented meshes (m).

use nalgebra::Point3;
use std::collections::HashMap;

/// Axis-aligned box with edge lengths `edges_m` centred at the origin: 8
/// vertices, 12 outward triangles.
pub fn box_mesh(edges_m: [f64; 3]) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let [a, b, c] = edges_m.map(|e| e / 2.0);
    let v = (0..8)
        .map(|k| {
            Point3::new(
                if k & 1 == 1 { a } else { -a },
                if k & 2 == 2 { b } else { -b },
                if k & 4 == 4 { c } else { -c },
            )
        })
        .collect();
    const QUADS: [[u32; 4]; 6] = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let t = QUADS
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    (v, t)
}

/// Sphere of radius `radius_m` centred at the origin: the icosphere, an
/// icosahedron subdivided `level` times (20·4^level outward triangles,
/// 10·4^level + 2 vertices) with every vertex on the sphere. The one
/// icosphere generator of the crate (scene sphere particles and tests use
/// it); it is [`ellipsoid_mesh`] with three equal semi-axes.
pub fn icosphere(radius_m: f64, level: u32) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    ellipsoid_mesh([radius_m; 3], level)
}

/// Ellipsoid with semi-axes `semi_axes_m` (along x, y, z): an icosahedron
/// subdivided `level` times (20·4^level triangles, 10·4^level + 2 vertices),
/// projected to the unit sphere, then scaled. Every vertex lies on the
/// ellipsoid; the mesh is centrally symmetric.
pub fn ellipsoid_mesh(semi_axes_m: [f64; 3], level: u32) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let p = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = vec![
        [-1.0, p, 0.0],
        [1.0, p, 0.0],
        [-1.0, -p, 0.0],
        [1.0, -p, 0.0],
        [0.0, -1.0, p],
        [0.0, 1.0, p],
        [0.0, -1.0, -p],
        [0.0, 1.0, -p],
        [p, 0.0, -1.0],
        [p, 0.0, 1.0],
        [-p, 0.0, -1.0],
        [-p, 0.0, 1.0],
    ];
    let normalise = |x: [f64; 3]| {
        let n = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
        [x[0] / n, x[1] / n, x[2] / n]
    };
    for x in v.iter_mut() {
        *x = normalise(*x);
    }
    let mut t: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut nt = Vec::with_capacity(t.len() * 4);
        for tri in &t {
            let mut m = [0u32; 3];
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                m[k] = *mid.entry(key).or_insert_with(|| {
                    let (pa, pb) = (v[a as usize], v[b as usize]);
                    v.push(normalise([pa[0] + pb[0], pa[1] + pb[1], pa[2] + pb[2]]));
                    (v.len() - 1) as u32
                });
            }
            nt.push([tri[0], m[0], m[2]]);
            nt.push([tri[1], m[1], m[0]]);
            nt.push([tri[2], m[2], m[1]]);
            nt.push([m[0], m[1], m[2]]);
        }
        t = nt;
    }
    let pts = v
        .iter()
        .map(|x| {
            Point3::new(
                x[0] * semi_axes_m[0],
                x[1] * semi_axes_m[1],
                x[2] * semi_axes_m[2],
            )
        })
        .collect();
    (pts, t)
}

/// Geodesic sphere of frequency `freq`: every icosahedron face split into
/// freq² triangles (20·freq² outward triangles, 10·freq² + 2 vertices),
/// projected to the unit sphere; then every vertex u moves to
/// `radius(u)·u` (m). Any positive `radius` gives a closed star-shaped,
/// non-self-intersecting mesh, so this generates test grains of any size:
/// spheres, ellipsoids, and rough "scanned" surfaces (radius with noise).
pub fn geodesic_star_mesh(
    freq: u32,
    radius: impl Fn(&nalgebra::Vector3<f64>) -> f64,
) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    use nalgebra::Vector3;
    let (ico_v, ico_t) = ellipsoid_mesh([1.0; 3], 0);
    let n = freq.max(1) as usize;
    let ico: Vec<Vector3<f64>> = ico_v.iter().map(|p| p.coords).collect();
    let mut verts: Vec<Vector3<f64>> = ico.clone();
    // Interior points of every icosahedron edge, shared by its two faces.
    let mut edge_pts: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    let mut edge = |a: u32, b: u32, verts: &mut Vec<Vector3<f64>>| -> Vec<u32> {
        let key = (a.min(b), a.max(b));
        let list = edge_pts.entry(key).or_insert_with(|| {
            let (p, q) = (ico[key.0 as usize], ico[key.1 as usize]);
            (1..n)
                .map(|k| {
                    let t = k as f64 / n as f64;
                    verts.push((p * (1.0 - t) + q * t).normalize());
                    (verts.len() - 1) as u32
                })
                .collect()
        });
        if a < b {
            list.clone()
        } else {
            list.iter().rev().copied().collect()
        }
    };
    let mut tris = Vec::with_capacity(20 * n * n);
    for f in &ico_t {
        let [a, b, c] = *f;
        let ab = edge(a, b, &mut verts);
        let ac = edge(a, c, &mut verts);
        let bc = edge(b, c, &mut verts);
        // grid[i][j]: the point a + i/n (b − a) + j/n (c − a), i + j ≤ n.
        let mut grid: Vec<Vec<u32>> = Vec::with_capacity(n + 1);
        for i in 0..=n {
            let mut row = Vec::with_capacity(n + 1 - i);
            for j in 0..=(n - i) {
                let id = match (i, j) {
                    (0, 0) => a,
                    (i, 0) if i == n => b,
                    (0, j) if j == n => c,
                    (i, 0) => ab[i - 1],
                    (0, j) => ac[j - 1],
                    (i, j) if i + j == n => bc[j - 1],
                    (i, j) => {
                        let (pa, pb, pc) = (ico[a as usize], ico[b as usize], ico[c as usize]);
                        let (s, t) = (i as f64 / n as f64, j as f64 / n as f64);
                        verts.push((pa + (pb - pa) * s + (pc - pa) * t).normalize());
                        (verts.len() - 1) as u32
                    }
                };
                row.push(id);
            }
            grid.push(row);
        }
        for i in 0..n {
            for j in 0..(n - i) {
                tris.push([grid[i][j], grid[i + 1][j], grid[i][j + 1]]);
                if i + j + 1 < n {
                    tris.push([grid[i + 1][j], grid[i + 1][j + 1], grid[i][j + 1]]);
                }
            }
        }
    }
    let pts = verts.iter().map(|u| Point3::from(u * radius(u))).collect();
    (pts, tris)
}
