//! The particle's convex hull as a support-query structure: h_p(r) and the
//! support vertices only depend on the hull, and a hill climb over the hull's
//! vertex graph finds the support vertex in a few steps (a local maximum of a
//! linear function over a convex polytope's vertex graph is global).

use crate::orient::{convex_hull_indexed, HullError};
use nalgebra::{Point3, Vector3};

/// Convex hull of a particle with vertex adjacency, for fast support queries.
#[derive(Debug, Clone)]
pub struct ConvexSupport {
    /// Hull vertices, body frame, m.
    pub points: Vec<Vector3<f64>>,
    /// Hull triangles (indices into `points`), outward-oriented.
    pub faces: Vec<[usize; 3]>,
    /// Unit outward normals of `faces`.
    pub normals: Vec<Vector3<f64>>,
    /// Undirected hull edges (including the diagonals of coplanar faces).
    pub edges: Vec<[usize; 2]>,
    /// CSR adjacency: neighbours of vertex i are `adj[adj_start[i]..adj_start[i + 1]]`.
    adj_start: Vec<usize>,
    adj: Vec<usize>,
    /// CSR vertex → incident faces.
    vf_start: Vec<usize>,
    vf: Vec<usize>,
    /// Largest |v| over the hull vertices, m.
    pub radius_m: f64,
}

impl ConvexSupport {
    /// Hull of `vertices` (body frame, m).
    pub fn new(vertices: &[Point3<f64>]) -> Result<Self, HullError> {
        let input: Vec<Vector3<f64>> = vertices.iter().map(|p| p.coords).collect();
        let tris = convex_hull_indexed(&input)?;
        // Compact to the used vertices.
        let mut map = vec![usize::MAX; input.len()];
        let mut points = Vec::new();
        let mut faces = Vec::with_capacity(tris.len());
        for t in &tris {
            let mut f = [0usize; 3];
            for k in 0..3 {
                let i = t[k] as usize;
                if map[i] == usize::MAX {
                    map[i] = points.len();
                    points.push(input[i]);
                }
                f[k] = map[i];
            }
            faces.push(f);
        }
        let centre = points.iter().sum::<Vector3<f64>>() / points.len().max(1) as f64;
        let mut normals = Vec::with_capacity(faces.len());
        for f in faces.iter_mut() {
            let n = (points[f[1]] - points[f[0]]).cross(&(points[f[2]] - points[f[0]]));
            let mut n = if n.norm() > 0.0 { n.normalize() } else { n };
            if n.dot(&(points[f[0]] - centre)) < 0.0 {
                f.swap(1, 2);
                n = -n;
            }
            normals.push(n);
        }
        let mut edges: Vec<[usize; 2]> = faces
            .iter()
            .flat_map(|f| {
                (0..3).map(move |k| {
                    let (a, b) = (f[k], f[(k + 1) % 3]);
                    [a.min(b), a.max(b)]
                })
            })
            .collect();
        edges.sort_unstable();
        edges.dedup();
        let mut deg = vec![0usize; points.len() + 1];
        for e in &edges {
            deg[e[0]] += 1;
            deg[e[1]] += 1;
        }
        let mut adj_start = vec![0usize; points.len() + 1];
        for i in 0..points.len() {
            adj_start[i + 1] = adj_start[i] + deg[i];
        }
        let mut fill = adj_start.clone();
        let mut adj = vec![0usize; adj_start[points.len()]];
        for e in &edges {
            adj[fill[e[0]]] = e[1];
            fill[e[0]] += 1;
            adj[fill[e[1]]] = e[0];
            fill[e[1]] += 1;
        }
        let mut vf_start = vec![0usize; points.len() + 1];
        for f in &faces {
            for &i in f {
                vf_start[i + 1] += 1;
            }
        }
        for i in 0..points.len() {
            vf_start[i + 1] += vf_start[i];
        }
        let mut fill = vf_start.clone();
        let mut vf = vec![0usize; vf_start[points.len()]];
        for (k, f) in faces.iter().enumerate() {
            for &i in f {
                vf[fill[i]] = k;
                fill[i] += 1;
            }
        }
        let radius_m = points.iter().map(|p| p.norm()).fold(0.0, f64::max);
        Ok(ConvexSupport {
            points,
            faces,
            normals,
            edges,
            adj_start,
            adj,
            vf_start,
            vf,
            radius_m,
        })
    }

    /// Neighbours of hull vertex `i` on the hull's edge graph.
    pub fn neighbours(&self, i: usize) -> &[usize] {
        &self.adj[self.adj_start[i]..self.adj_start[i + 1]]
    }

    /// Faces incident to hull vertex `i` (indices into `faces`).
    pub fn faces_of(&self, i: usize) -> &[usize] {
        &self.vf[self.vf_start[i]..self.vf_start[i + 1]]
    }

    /// The cap of hull vertices with v·r ≥ max_v v·r − `delta`, by a
    /// breadth-first search over the vertex graph from the support vertex
    /// (the vertices of a polytope in a half-space induce a connected
    /// subgraph), so the cost is proportional to the cap, not the hull.
    /// Returns the vertex indices (unsorted) and max_v v·r.
    pub fn cap(&self, r: &Vector3<f64>, delta: f64, hint: &mut usize) -> (Vec<usize>, f64) {
        let (top, hi) = self.argmax(r, hint);
        let lim = hi - delta;
        let mut out = vec![top];
        let mut seen = std::collections::HashSet::from([top]);
        let mut k = 0;
        while k < out.len() {
            let i = out[k];
            k += 1;
            for &j in self.neighbours(i) {
                if self.points[j].dot(r) >= lim && seen.insert(j) {
                    out.push(j);
                }
            }
        }
        (out, hi)
    }

    /// Support vertex along `r`: (index, max_v v·r), by steepest ascent on the
    /// vertex graph from `*hint` (updated). No allocation.
    pub fn argmax(&self, r: &Vector3<f64>, hint: &mut usize) -> (usize, f64) {
        let mut i = if *hint < self.points.len() { *hint } else { 0 };
        let mut best = self.points[i].dot(r);
        loop {
            let mut next = i;
            for &j in self.neighbours(i) {
                let d = self.points[j].dot(r);
                if d > best {
                    best = d;
                    next = j;
                }
            }
            if next == i {
                break;
            }
            i = next;
        }
        *hint = i;
        (i, best)
    }

    /// (min_v v·r, max_v v·r) with warm-start hints (bottom, top).
    pub fn extent(&self, r: &Vector3<f64>, hints: &mut [usize; 2]) -> (f64, f64) {
        let (_, top) = self.argmax(r, &mut hints[1]);
        let (_, bot) = self.argmax(&(-r), &mut hints[0]);
        (-bot, top)
    }

    /// Particle height h_p(r) = max v·r − min v·r (docs/model.md §1.1), m, with hints.
    pub fn height_m(&self, r: &Vector3<f64>, hints: &mut [usize; 2]) -> f64 {
        let (lo, hi) = self.extent(r, hints);
        hi - lo
    }

    /// Brute-force (min, max) of v·r over all hull vertices.
    pub fn extent_brute(&self, r: &Vector3<f64>) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for p in &self.points {
            let d = p.dot(r);
            lo = lo.min(d);
            hi = hi.max(d);
        }
        (lo, hi)
    }

    /// Exact largest width (the diameter: max over vertex pairs), m, and
    /// its unit direction.
    pub fn max_width_exact(&self) -> (f64, Vector3<f64>) {
        let mut best = (0.0, Vector3::z());
        for i in 0..self.points.len() {
            for j in i + 1..self.points.len() {
                let d = self.points[i] - self.points[j];
                let n = d.norm();
                if n > best.0 {
                    best = (n, d / n);
                }
            }
        }
        best
    }

    /// Exact smallest width, m, and its unit direction: the minimum of h_p
    /// over the face normals (face–vertex) and the common normals of edge
    /// pairs (edge–edge), where the minimum of a polytope's width is
    /// attained. O(E²); meant for small hulls (the example particle).
    pub fn min_width_exact(&self) -> (f64, Vector3<f64>) {
        let mut best = (f64::INFINITY, Vector3::z());
        let mut consider = |r: Vector3<f64>| {
            let (lo, hi) = self.extent_brute(&r);
            if hi - lo < best.0 {
                best = (hi - lo, r);
            }
        };
        for n in &self.normals {
            consider(*n);
        }
        for (k, e1) in self.edges.iter().enumerate() {
            let d1 = self.points[e1[1]] - self.points[e1[0]];
            for e2 in &self.edges[k + 1..] {
                let d2 = self.points[e2[1]] - self.points[e2[0]];
                let c = d1.cross(&d2);
                let n = c.norm();
                if n > 1e-12 * d1.norm() * d2.norm() {
                    consider(c / n);
                }
            }
        }
        best
    }
}
