//! Convex hull of a point set with the triangles indexed into the input
//! (parry3d-f64's quickhull, which works on glam vectors and returns its own
//! compacted vertex list; this maps it back).

use nalgebra::Vector3;
use parry3d_f64::math::Vector3 as GVec3;
use std::collections::HashMap;
use thiserror::Error;

/// Failure of [`convex_hull_indexed`].
#[derive(Debug, Error)]
pub enum HullError {
    /// parry3d's `try_convex_hull` reported an error (fewer than 3 points,
    /// or a degenerate or numerically undecidable input).
    #[error("convex hull of {n} points failed in parry3d: {msg}")]
    Parry {
        /// Number of input points.
        n: usize,
        /// parry's error, formatted.
        msg: String,
    },
    /// A hull vertex returned by parry is not one of the input points.
    #[error("convex hull returned a vertex that is not an input point: {0:?}")]
    UnknownVertex([f64; 3]),
}

/// Convex hull of `points`: triangles as indices into `points` (input points
/// that are not hull vertices are simply unused). Up to
/// [`LARGE_HULL_POINTS`] points by parry's quickhull, more by
/// [`quickhull_large`].
///
/// Small inputs: triangles as indices into `points` (input points
/// that are not hull vertices are simply unused). The orientation returned
/// by parry is passed on unchanged (callers that rely on it re-orient
/// against an interior point). Exact duplicates in the input are allowed;
/// they map to the first occurrence.
pub fn convex_hull_indexed(points: &[Vector3<f64>]) -> Result<Vec<[u32; 3]>, HullError> {
    if points.len() > LARGE_HULL_POINTS {
        return quickhull_large(points);
    }
    let g: Vec<GVec3> = points.iter().map(|p| GVec3::new(p.x, p.y, p.z)).collect();
    let (verts, tris) =
        parry3d_f64::transformation::try_convex_hull(&g).map_err(|e| HullError::Parry {
            n: points.len(),
            msg: format!("{e:?}"),
        })?;
    let mut by_bits: HashMap<[u64; 3], u32> = HashMap::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        by_bits
            .entry([p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .or_insert(i as u32);
    }
    let map: Vec<u32> = verts
        .iter()
        .map(|v| {
            by_bits
                .get(&[v.x.to_bits(), v.y.to_bits(), v.z.to_bits()])
                .copied()
                .ok_or(HullError::UnknownVertex([v.x, v.y, v.z]))
        })
        .collect::<Result<_, _>>()?;
    Ok(tris
        .iter()
        .map(|t| [map[t[0] as usize], map[t[1] as usize], map[t[2] as usize]])
        .collect())
}

/// Inputs with more points than this use [`quickhull_large`] (parry's
/// quickhull clears a buffer of the input's size for every hull vertex it
/// adds, quadratic for a scan whose 10⁵–10⁶ vertices are all on the hull).
pub const LARGE_HULL_POINTS: usize = 50_000;

/// Convex hull of many points by incremental quickhull with conflict lists
/// (every face keeps the points outside it; the farthest one is added, the
/// faces it sees are replaced by a cone over their horizon and their points
/// go to the new faces): expected O(n log n). Triangles index into
/// `points`, outward (counter-clockwise seen from outside). Points within
/// a relative 1e-12 of a face's plane count as inside.
pub fn quickhull_large(points: &[Vector3<f64>]) -> Result<Vec<[u32; 3]>, HullError> {
    #[derive(Clone)]
    struct Face {
        v: [usize; 3],
        nb: [usize; 3],
        n: Vector3<f64>,
        d: f64,
        alive: bool,
        outside: Vec<usize>,
    }
    let fail = |msg: &str| HullError::Parry {
        n: points.len(),
        msg: msg.to_string(),
    };
    let n = points.len();
    if n < 4 {
        return Err(fail("fewer than 4 points"));
    }
    let scale = points
        .iter()
        .map(|p| p.abs().sum())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let eps = 1e-12 * scale;
    // Initial tetrahedron: extreme x pair, farthest from their line, then
    // from their plane.
    let (mut i0, mut i1) = (0, 0);
    for (i, p) in points.iter().enumerate() {
        if p.x < points[i0].x {
            i0 = i;
        }
        if p.x > points[i1].x {
            i1 = i;
        }
    }
    let dir = points[i1] - points[i0];
    if dir.norm() <= eps {
        return Err(fail("all points coincide"));
    }
    let i2 = (0..n)
        .max_by(|&a, &b| {
            let da = dir.cross(&(points[a] - points[i0])).norm();
            let db = dir.cross(&(points[b] - points[i0])).norm();
            da.total_cmp(&db)
        })
        .unwrap_or(0);
    let nrm = dir.cross(&(points[i2] - points[i0]));
    if nrm.norm() <= eps * dir.norm() {
        return Err(fail("all points are collinear"));
    }
    let i3 = (0..n)
        .max_by(|&a, &b| {
            let da = nrm.dot(&(points[a] - points[i0])).abs();
            let db = nrm.dot(&(points[b] - points[i0])).abs();
            da.total_cmp(&db)
        })
        .unwrap_or(0);
    if nrm.dot(&(points[i3] - points[i0])).abs() <= eps * nrm.norm() {
        return Err(fail("all points are coplanar"));
    }
    let mut faces: Vec<Face> = Vec::new();
    let make = |v: [usize; 3]| -> Face {
        let n = (points[v[1]] - points[v[0]]).cross(&(points[v[2]] - points[v[0]]));
        let n = n / n.norm();
        Face {
            v,
            nb: [usize::MAX; 3],
            n,
            d: n.dot(&points[v[0]]),
            alive: true,
            outside: Vec::new(),
        }
    };
    // Orient the tetrahedron outward.
    let (a, b, c, d) = if nrm.dot(&(points[i3] - points[i0])) > 0.0 {
        (i0, i2, i1, i3)
    } else {
        (i0, i1, i2, i3)
    };
    // Faces of tetra (a, b, c) with apex d below (a, b, c) outward.
    for v in [[a, b, c], [a, d, b], [b, d, c], [c, d, a]] {
        faces.push(make(v));
    }
    // Adjacency by directed edges.
    let link = |faces: &mut Vec<Face>, ids: &[usize]| {
        let mut by_edge: HashMap<(usize, usize), (usize, usize)> = HashMap::new();
        for &f in ids {
            for k in 0..3 {
                by_edge.insert((faces[f].v[k], faces[f].v[(k + 1) % 3]), (f, k));
            }
        }
        for &f in ids {
            for k in 0..3 {
                let (p, q) = (faces[f].v[k], faces[f].v[(k + 1) % 3]);
                if let Some(&(g, _)) = by_edge.get(&(q, p)) {
                    faces[f].nb[k] = g;
                }
            }
        }
    };
    link(&mut faces, &[0, 1, 2, 3]);
    for (i, &p) in points.iter().enumerate() {
        if [a, b, c, d].contains(&i) {
            continue;
        }
        if let Some(f) = (0..4).find(|&f| faces[f].n.dot(&p) - faces[f].d > eps) {
            faces[f].outside.push(i);
        }
    }
    let mut stack: Vec<usize> = (0..4).filter(|&f| !faces[f].outside.is_empty()).collect();
    let mut visible_mark: Vec<u32> = vec![0; 4];
    let mut stamp = 0u32;
    while let Some(f0) = stack.pop() {
        if !faces[f0].alive || faces[f0].outside.is_empty() {
            continue;
        }
        let apex = *faces[f0]
            .outside
            .iter()
            .max_by(|&&x, &&y| {
                let fx = faces[f0].n.dot(&points[x]);
                let fy = faces[f0].n.dot(&points[y]);
                fx.total_cmp(&fy)
            })
            .expect("non-empty");
        let pa = points[apex];
        stamp += 1;
        visible_mark.resize(faces.len(), 0);
        let mut visible = vec![f0];
        visible_mark[f0] = stamp;
        let mut k = 0;
        while k < visible.len() {
            let f = visible[k];
            k += 1;
            for &g in &faces[f].nb {
                if visible_mark[g] != stamp && faces[g].n.dot(&pa) - faces[g].d > eps {
                    visible_mark[g] = stamp;
                    visible.push(g);
                }
            }
        }
        // Horizon: directed edges of visible faces whose neighbour is not visible.
        let mut horizon: Vec<(usize, usize, usize)> = Vec::new(); // (p, q, outer face)
        for &f in &visible {
            for k in 0..3 {
                let g = faces[f].nb[k];
                if visible_mark[g] != stamp {
                    horizon.push((faces[f].v[k], faces[f].v[(k + 1) % 3], g));
                }
            }
        }
        let mut orphans: Vec<usize> = Vec::new();
        for &f in &visible {
            faces[f].alive = false;
            orphans.append(&mut faces[f].outside);
        }
        let first_new = faces.len();
        let mut start_of: HashMap<usize, usize> = HashMap::with_capacity(horizon.len());
        for &(p, q, g) in &horizon {
            let id = faces.len();
            let mut nf = make([p, q, apex]);
            nf.nb[0] = g;
            faces.push(nf);
            if start_of.insert(p, id).is_some() {
                return Err(fail(
                    "horizon is not a simple loop (numerically undecidable input)",
                ));
            }
            // The outer face's edge (q, p) now borders the new face.
            let gf = &mut faces[g];
            for k in 0..3 {
                if gf.v[k] == q && gf.v[(k + 1) % 3] == p {
                    gf.nb[k] = id;
                }
            }
        }
        for id in first_new..faces.len() {
            let [p, q, _] = faces[id].v;
            // Across (q, apex): the new face starting at q; across (apex, p):
            // the new face ending at p, i.e. whose edge (x, p) has x → p.
            let next = *start_of
                .get(&q)
                .ok_or_else(|| fail("horizon is not closed"))?;
            faces[id].nb[1] = next;
            faces[next].nb[2] = id;
            let _ = p;
        }
        for &i in &orphans {
            if i == apex {
                continue;
            }
            let pt = points[i];
            if let Some(f) =
                (first_new..faces.len()).find(|&f| faces[f].n.dot(&pt) - faces[f].d > eps)
            {
                faces[f].outside.push(i);
            }
        }
        stack.extend((first_new..faces.len()).filter(|&f| !faces[f].outside.is_empty()));
    }
    Ok(faces
        .iter()
        .filter(|f| f.alive)
        .map(|f| [f.v[0] as u32, f.v[1] as u32, f.v[2] as u32])
        .collect())
}
