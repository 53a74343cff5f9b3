//! Support orientations (docs/model.md §1.1): the critical points of the particle
//! height h_p(r) = h_D(r) on the unit sphere, where h_D is the support
//! function of the difference body D = K ⊕ (−K) of the particle's convex
//! hull K.
//!
//! Method:
//! 1. **Sampling**: an antipodally symmetric Fibonacci grid of
//!    [`SupportOptions::n_samples`] directions, triangulated by its convex
//!    hull; h_p at every sample (hill-climbing support queries).
//! 2. **Discrete critical points** on the sample graph, with the total order
//!    (h, index) (a symbolic perturbation that makes ties harmless): no lower
//!    neighbour ⇒ minimum, no higher ⇒ maximum, 2m ≥ 4 sign changes of
//!    h − h(centre) around the ring ⇒ saddle of multiplicity m − 1. The
//!    discrete counts satisfy #max − #saddle + #min = 2 exactly.
//! 3. **Persistence simplification** on the grid modulo r ~ −r (a
//!    projective plane): union–find over sub- and superlevel sets pairs
//!    every extremum but the global ones with a saddle (elder rule); pairs
//!    of persistence |Δh| below [`SupportOptions::persistence`] are
//!    cancelled, then more in order of persistence while more than
//!    [`SupportOptions::max_pairs`] antipodal pairs remain
//!    ([`Simplification`] reports it; docs/validation/scanned-grains.md).
//! 4. **Refinement**, exact per configuration: zoom on a local grid around the
//!    detection until few hull vertices are nearly active on either side,
//!    then enumerate the configurations of those vertices (active sets are
//!    caps found by graph search, [`ConvexSupport::cap`]) — vertex–vertex
//!    (r ∥ a − b: maxima), edge–vertex, vertex–edge and parallel edges (r
//!    along the common perpendicular: saddles), face–vertex and edge–edge
//!    (r the face normal or e1 × e2: minima) — and keep the nearest candidate
//!    that is verified critical of the same kind: h_p(r)·r lies in the face of
//!    D that supports r (the projections of the top and bottom support faces
//!    onto the plane ⊥ r overlap), and that face has dimension 0 (maximum),
//!    1 (saddle) or 2 (minimum).
//! 5. **De-duplication** (angle < 1e-7 rad), optional merging of clusters of
//!    detections closer than [`SupportOptions::merge_angle_rad`] (their
//!    Morse indices add), **antipodal closure** (r and −r listed together),
//!    and `extra_pairs` well-spread extra pairs (farthest point from the set).

use super::convex::ConvexSupport;
use super::Particle;
use crate::orient::{angle_between, angles_from_r, convex_hull_indexed};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Type of a support orientation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum CriticalKind {
    /// Local maximum of h_p (vertex–vertex contact).
    Max,
    /// Local minimum of h_p (face–vertex or edge–edge contact).
    Min,
    /// Saddle of h_p (edge–vertex contact).
    Saddle,
    /// An extra, well-spread orientation added for interpolation accuracy.
    Extra,
}

impl CriticalKind {
    /// Morse index contribution: +1 for extrema, −1 for saddles, 0 for extras.
    pub fn morse_sign(self) -> i64 {
        match self {
            CriticalKind::Max | CriticalKind::Min => 1,
            CriticalKind::Saddle => -1,
            CriticalKind::Extra => 0,
        }
    }
}

/// One support orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SupportOrientation {
    /// Unit orientation vector, body frame.
    pub r_body: Vector3<f64>,
    /// α of r, rad ([`crate::orient::angles_from_r`]).
    pub alpha: f64,
    /// β of r, rad.
    pub beta: f64,
    /// Particle height h_p(r), m.
    pub h_p_m: f64,
    /// Critical point type.
    pub kind: CriticalKind,
}

/// The antipodally closed set of support orientations of a particle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrientationSet {
    /// The orientations; r and −r are adjacent (pairs at 2k, 2k + 1).
    pub orientations: Vec<SupportOrientation>,
    /// Smallest width (min of h_p), m.
    pub h_min_m: f64,
    /// Largest width (max of h_p), m.
    pub h_max_m: f64,
    /// Number of maxima (both members of each pair counted).
    pub n_max: usize,
    /// Number of minima.
    pub n_min: usize,
    /// Number of saddles.
    pub n_saddle: usize,
    /// Number of extra orientations.
    pub n_extra: usize,
    /// #max − #saddle + #min (2 for a Morse function on the sphere).
    pub morse: i64,
}

/// Accuracy knobs of [`support_orientations_with`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupportOptions {
    /// Number of sample directions on the sphere (rounded up to even).
    pub n_samples: usize,
    /// Detections closer than this (rad) are merged into one critical
    /// point whose Morse index is the sum of theirs (0 drops them). 0 keeps
    /// every detection; a mesh that approximates a smooth surface needs
    /// about its facet angle to suppress discretisation artefacts.
    pub merge_angle_rad: f64,
    /// Hulls with at most this many vertices are searched exhaustively
    /// ([`exhaustive_critical_points`]: exact and complete, even for
    /// nearly degenerate max–saddle pairs closer than the sample spacing);
    /// larger ones by sampling and refinement. 0 forces sampling.
    pub exhaustive_max_vertices: usize,
    /// Persistence threshold: grid critical pairs (extremum, saddle) whose
    /// heights differ by less are cancelled before refinement.
    pub persistence: Persistence,
    /// Orientation budget: at most this many antipodal pairs of critical
    /// points (more pairs are cancelled in order of persistence).
    pub max_pairs: usize,
}

impl SupportOptions {
    /// Default orientation budget, antipodal pairs.
    pub const DEFAULT_MAX_PAIRS: usize = 100;
}

impl Default for SupportOptions {
    fn default() -> Self {
        SupportOptions {
            n_samples: 20_000,
            merge_angle_rad: 0.0,
            exhaustive_max_vertices: 300,
            persistence: Persistence::DEFAULT,
            max_pairs: Self::DEFAULT_MAX_PAIRS,
        }
    }
}

/// Diagnostics of one search (beyond the set itself).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SupportStats {
    /// Discrete maxima, minima and saddles (with multiplicity) on the grid.
    pub discrete: [usize; 3],
    /// Detections whose refinement found no verified critical point (after
    /// a persistence simplification they are kept at their grid direction).
    pub dropped: usize,
    /// Detections merged into others (duplicates or clusters).
    pub merged: usize,
    /// Whether the exhaustive enumeration produced the set (the sampling
    /// detections then only cross-check it).
    pub exhaustive: bool,
    /// Refined sampling detections not found in the exhaustive set (0
    /// expected; only counted when `exhaustive`).
    pub not_in_exhaustive: usize,
    /// The persistence simplification of the grid critical points.
    pub simplification: Simplification,
    /// Detections left for refinement after simplification (both members
    /// of each antipodal pair).
    pub kept_detections: usize,
    /// Largest |h_p(r) − Σ w_i h_p(r_i)| over the sample grid, m: the error
    /// of the spherical Delaunay interpolation (docs/model.md §1.4) of h_p
    /// from the final orientation set (NaN if the set cannot be
    /// triangulated).
    pub h_p_interp_error_m: f64,
}

/// Support orientations with default options ([`SupportOptions::default`])
/// and `extra_pairs` additional well-spread antipodal pairs.
///
/// # Panics
/// If the particle's convex hull cannot be built, which cannot happen for a
/// [`Particle`] that passed validation (closed, non-zero volume).
pub fn support_orientations(p: &Particle, extra_pairs: usize) -> OrientationSet {
    support_orientations_with(p, extra_pairs, &SupportOptions::default()).0
}

/// Support orientations with explicit options, plus search diagnostics.
///
/// # Panics
/// As [`support_orientations`].
pub fn support_orientations_with(
    p: &Particle,
    extra_pairs: usize,
    opt: &SupportOptions,
) -> (OrientationSet, SupportStats) {
    let hull = p
        .convex_support()
        .expect("a validated particle has a convex hull");
    search(&hull, extra_pairs, opt)
}

/// A sample grid on the sphere with its triangulation rings.
struct SphereGrid {
    points: Vec<Vector3<f64>>,
    ring_start: Vec<usize>,
    ring: Vec<usize>,
}

impl SphereGrid {
    /// Antipodally symmetric Fibonacci grid (points 2i and 2i + 1 are
    /// antipodes), slightly rotated off the coordinate axes.
    fn new(n_samples: usize) -> SphereGrid {
        let m = n_samples.div_ceil(2).max(8);
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let rot = nalgebra::Rotation3::from_euler_angles(0.1234, 0.2345, 0.3456);
        let mut points = Vec::with_capacity(2 * m);
        for i in 0..m {
            let z = (i as f64 + 0.5) / m as f64;
            let rho = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            let p = rot * Vector3::new(rho * phi.cos(), rho * phi.sin(), z);
            points.push(p);
            points.push(-p);
        }
        let tris = convex_hull_indexed(&points).expect("Fibonacci points are in convex position");
        let n = points.len();
        // Link of every vertex: for a CCW (outward) triangle (a, b, c) the
        // link of a contains b → c.
        let mut next: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
        for t in &tris {
            let mut t = [t[0] as usize, t[1] as usize, t[2] as usize];
            let nrm = (points[t[1]] - points[t[0]]).cross(&(points[t[2]] - points[t[0]]));
            if nrm.dot(&points[t[0]]) < 0.0 {
                t.swap(1, 2);
            }
            for k in 0..3 {
                next[t[k]].push((t[(k + 1) % 3], t[(k + 2) % 3]));
            }
        }
        let mut ring_start = Vec::with_capacity(n + 1);
        let mut ring = Vec::with_capacity(6 * n);
        ring_start.push(0);
        for links in &next {
            if let Some(&(first, _)) = links.first() {
                let mut x = first;
                for _ in 0..links.len() {
                    ring.push(x);
                    match links.iter().find(|(a, _)| *a == x) {
                        Some(&(_, b)) => x = b,
                        None => break,
                    }
                    if x == first {
                        break;
                    }
                }
            }
            ring_start.push(ring.len());
        }
        SphereGrid {
            points,
            ring_start,
            ring,
        }
    }

    fn ring(&self, i: usize) -> &[usize] {
        &self.ring[self.ring_start[i]..self.ring_start[i + 1]]
    }
}

/// Classification of a vertex from the signs (true = higher) around its
/// cyclic ring: Some((kind, multiplicity)) for critical points.
fn classify_ring(higher: impl Iterator<Item = bool> + Clone) -> Option<(CriticalKind, usize)> {
    let v: Vec<bool> = higher.collect();
    if v.is_empty() {
        return None;
    }
    if v.iter().all(|&h| h) {
        return Some((CriticalKind::Min, 1));
    }
    if v.iter().all(|&h| !h) {
        return Some((CriticalKind::Max, 1));
    }
    let changes = (0..v.len())
        .filter(|&k| v[k] != v[(k + 1) % v.len()])
        .count();
    if changes >= 4 {
        Some((CriticalKind::Saddle, changes / 2 - 1))
    } else {
        None
    }
}

/// Strict total order on samples: (h, index).
#[inline]
fn higher(h: &[f64], a: usize, b: usize) -> bool {
    h[a] > h[b] || (h[a] == h[b] && a > b)
}

fn search(
    hull: &ConvexSupport,
    extra_pairs: usize,
    opt: &SupportOptions,
) -> (OrientationSet, SupportStats) {
    let grid = SphereGrid::new(opt.n_samples);
    let n = grid.points.len();
    // Heights in BFS order, warm-starting the hill climb from the parent.
    let mut h = vec![f64::NAN; n];
    let mut hints = vec![[0usize; 2]; n];
    let mut queue = std::collections::VecDeque::new();
    let mut seen = vec![false; n];
    seen[0] = true;
    queue.push_back((0usize, [0usize; 2]));
    while let Some((i, mut hint)) = queue.pop_front() {
        h[i] = hull.height_m(&grid.points[i], &mut hint);
        hints[i] = hint;
        for &j in grid.ring(i) {
            if !seen[j] {
                seen[j] = true;
                queue.push_back((j, hint));
            }
        }
    }
    let mut stats = SupportStats::default();
    let mut detections: Vec<(usize, CriticalKind, usize)> = Vec::new();
    for i in 0..n {
        if let Some((kind, mult)) = classify_ring(grid.ring(i).iter().map(|&j| higher(&h, j, i))) {
            let k = match kind {
                CriticalKind::Max => 0,
                CriticalKind::Min => 1,
                _ => 2,
            };
            stats.discrete[k] += mult;
            detections.push((i, kind, mult));
        }
    }
    let spacing = (4.0 * std::f64::consts::PI / n as f64).sqrt();
    // Persistence simplification on the antipodal quotient of the grid.
    let h_max_grid = h.iter().copied().fold(0.0, f64::max);
    let (detections, simplification) = simplify(
        &grid,
        &h,
        detections,
        opt.persistence.metres(
            h_max_grid,
            hull.points.len() <= Persistence::AUTO_EXACT_MAX_VERTICES,
        ),
        opt.max_pairs,
    );
    stats.kept_detections = detections.len();
    // Merge clusters of detections (index sum), if asked.
    let detections = merge_clusters(&grid, &h, detections, opt.merge_angle_rad, &mut stats);
    // Detections come in antipodal pairs (grid points 2k and 2k + 1 are
    // antipodes and h_p is even): refine one member of each pair, so that
    // the closed set has exactly the detected Morse count even where the two
    // members would refine to different, nearby critical points.
    let detected: std::collections::HashSet<(usize, CriticalKind)> =
        detections.iter().copied().collect();
    let detections: Vec<(usize, CriticalKind)> = detections
        .into_iter()
        .filter(|&(i, k)| i % 2 == 0 || !detected.contains(&(i ^ 1, k)))
        .collect();
    // Refine.
    let mut reps: Vec<(Vector3<f64>, CriticalKind)> = Vec::new();
    for &(i, kind) in &detections {
        let refined = refine(hull, &grid.points[i], kind, spacing, hints[i]).or_else(|| {
            refine(
                hull,
                &grid.points[i ^ 1],
                kind,
                spacing,
                [hints[i][1], hints[i][0]],
            )
            .map(|r| -r)
        });
        match refined {
            Some(r) => {
                let r = canonical_sign(r);
                if reps.iter().any(|(q, _)| angle_between(q, &r) < 1e-7) {
                    stats.merged += 1;
                } else {
                    reps.push((r, kind));
                }
            }
            None => {
                stats.dropped += 1;
                // A simplified critical point need not be one of h_p's own
                // (its pair partners were cancelled around it): keep it at
                // its grid direction so the set stays Morse-consistent.
                if !simplification.cancelled.is_empty() {
                    let r = canonical_sign(grid.points[i]);
                    if !reps.iter().any(|(q, _)| angle_between(q, &r) < 1e-7) {
                        reps.push((r, kind));
                    }
                }
            }
        }
    }
    // The exhaustive set is exact but unsimplified: used when the
    // simplification removed nothing, or only grid artefacts (the
    // simplified grid has the exact set's count of each kind).
    let exact = (hull.points.len() <= opt.exhaustive_max_vertices)
        .then(|| exhaustive_critical_points(hull))
        .filter(|exact| {
            let n = |k| exact.iter().filter(|(_, q)| *q == k).count();
            simplification.cancelled.is_empty()
                || [
                    n(CriticalKind::Max),
                    n(CriticalKind::Min),
                    n(CriticalKind::Saddle),
                ] == simplification.after
        });
    if let Some(exact) = exact {
        stats.exhaustive = true;
        stats.not_in_exhaustive = reps
            .iter()
            .filter(|(r, k)| {
                !exact
                    .iter()
                    .any(|(q, kq)| kq == k && angle_between(q, r) < 1e-6)
            })
            .count();
        reps = exact;
    }
    // Extra pairs: farthest sample point from the set (antipodes included).
    let mut extra = Vec::new();
    if extra_pairs > 0 {
        let mut closeness: Vec<f64> = grid
            .points
            .iter()
            .map(|p| reps.iter().map(|(q, _)| p.dot(q).abs()).fold(0.0, f64::max))
            .collect();
        for _ in 0..extra_pairs {
            let (best, _) =
                closeness
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f64::INFINITY),
                        |acc, (i, &c)| if c < acc.1 { (i, c) } else { acc },
                    );
            let r = canonical_sign(grid.points[best]);
            for (c, p) in closeness.iter_mut().zip(&grid.points) {
                *c = c.max(p.dot(&r).abs());
            }
            extra.push((r, CriticalKind::Extra));
        }
    }
    // Sort representatives by kind, then height (descending).
    let mut hints0 = [0usize; 2];
    let mut all: Vec<(Vector3<f64>, CriticalKind, f64)> = reps
        .into_iter()
        .chain(extra)
        .map(|(r, k)| (r, k, hull.height_m(&r, &mut hints0)))
        .collect();
    all.sort_by(|a, b| a.1.cmp(&b.1).then(b.2.total_cmp(&a.2)));
    let mut orientations = Vec::with_capacity(2 * all.len());
    for (r, kind, hp) in all {
        for s in [r, -r] {
            let (alpha, beta) = angles_from_r(&s);
            orientations.push(SupportOrientation {
                r_body: s,
                alpha,
                beta,
                h_p_m: hp,
                kind,
            });
        }
    }
    let count = |k| orientations.iter().filter(|o| o.kind == k).count();
    let (n_max, n_min, n_saddle, n_extra) = (
        count(CriticalKind::Max),
        count(CriticalKind::Min),
        count(CriticalKind::Saddle),
        count(CriticalKind::Extra),
    );
    let crit = orientations
        .iter()
        .filter(|o| o.kind != CriticalKind::Extra);
    let h_min_m = crit.clone().map(|o| o.h_p_m).fold(f64::INFINITY, f64::min);
    let h_max_m = crit.map(|o| o.h_p_m).fold(f64::NEG_INFINITY, f64::max);
    stats.simplification = simplification;
    stats.h_p_interp_error_m = interpolation_error_m(&grid.points, &h, &orientations);
    (
        OrientationSet {
            orientations,
            h_min_m,
            h_max_m,
            n_max,
            n_min,
            n_saddle,
            n_extra,
            morse: n_max as i64 - n_saddle as i64 + n_min as i64,
        },
        stats,
    )
}

/// Largest |h(p) − Σ w_i h_p(r_i)| over the points `p` (heights `h`), with
/// the spherical Delaunay weights of the orientation set; NaN if the set
/// cannot be triangulated.
fn interpolation_error_m(points: &[Vector3<f64>], h: &[f64], set: &[SupportOrientation]) -> f64 {
    let r: Vec<Vector3<f64>> = set.iter().map(|o| o.r_body).collect();
    let Ok(tri) = crate::orient::SphericalTriangulation::new(&r) else {
        return f64::NAN;
    };
    let mut hint = 0usize;
    points
        .iter()
        .zip(h)
        .map(|(p, &hp)| {
            let w = tri.weights(p, &mut hint);
            let hi: f64 = w.iter().map(|&(i, wi)| wi * set[i].h_p_m).sum();
            (hp - hi).abs()
        })
        .fold(0.0, f64::max)
}

/// Sign of r with its largest-magnitude component positive (a canonical
/// member of the pair ±r).
fn canonical_sign(r: Vector3<f64>) -> Vector3<f64> {
    let i = r.iamax();
    if r[i] < 0.0 {
        -r
    } else {
        r
    }
}

/// Groups detections closer than `angle` (single linkage; antipodal
/// detections are separate clusters) and replaces each group by one
/// detection whose Morse index is the group's sum: +1 → the group's most
/// extreme max (or min), −1 → its first saddle, 0 → dropped. With
/// `angle = 0` saddles of multiplicity m > 1 are kept once each.
fn merge_clusters(
    grid: &SphereGrid,
    h: &[f64],
    det: Vec<(usize, CriticalKind, usize)>,
    angle: f64,
    stats: &mut SupportStats,
) -> Vec<(usize, CriticalKind)> {
    if angle <= 0.0 {
        return det.into_iter().map(|(i, k, _)| (i, k)).collect();
    }
    let m = det.len();
    let mut parent: Vec<usize> = (0..m).collect();
    fn find(p: &mut [usize], i: usize) -> usize {
        let mut i = i;
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for a in 0..m {
        for b in a + 1..m {
            if angle_between(&grid.points[det[a].0], &grid.points[det[b].0]) < angle {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                parent[ra] = rb;
            }
        }
    }
    let mut out = Vec::new();
    for root in 0..m {
        let members: Vec<usize> = (0..m).filter(|&i| find(&mut parent, i) == root).collect();
        if members.is_empty() {
            continue;
        }
        let index: i64 = members
            .iter()
            .map(|&i| det[i].1.morse_sign() * det[i].2 as i64)
            .sum();
        let n_max = members
            .iter()
            .filter(|&&i| det[i].1 == CriticalKind::Max)
            .count();
        let n_min = members
            .iter()
            .filter(|&&i| det[i].1 == CriticalKind::Min)
            .count();
        let pick = match index {
            1 if n_max >= n_min && n_max > 0 => members
                .iter()
                .filter(|&&i| det[i].1 == CriticalKind::Max)
                .max_by(|&&a, &&b| h[det[a].0].total_cmp(&h[det[b].0]))
                .map(|&i| (det[i].0, CriticalKind::Max)),
            1 => members
                .iter()
                .filter(|&&i| det[i].1 == CriticalKind::Min)
                .min_by(|&&a, &&b| h[det[a].0].total_cmp(&h[det[b].0]))
                .map(|&i| (det[i].0, CriticalKind::Min)),
            -1 => members
                .iter()
                .find(|&&i| det[i].1 == CriticalKind::Saddle)
                .map(|&i| (det[i].0, CriticalKind::Saddle)),
            _ => None,
        };
        stats.merged += members.len() - usize::from(pick.is_some());
        out.extend(pick);
    }
    out
}

/// Zoom from a detection at sample `c0` to an exact critical point of
/// `kind` (see the module docs); None if none is verified nearby.
fn refine(
    hull: &ConvexSupport,
    c0: &Vector3<f64>,
    kind: CriticalKind,
    spacing: f64,
    hint: [usize; 2],
) -> Option<Vector3<f64>> {
    const K: i32 = 4;
    let mut c = *c0;
    let mut s = spacing / 2.0;
    let mut hint = hint;
    let scale = hull.radius_m;
    // Few nearly active vertices at the detection's own scale: enumerate
    // there directly (exact and robust for polyhedra with few vertices).
    let (t, b) = active_sets(hull, &c, 2.0 * scale * (K as f64) * s);
    if t.len() * b.len() <= 64 {
        if let Some(r) = enumerate_near(hull, &c, 2.0 * (K as f64) * s, kind) {
            return Some(r);
        }
    }
    for _attempt in 0..4 {
        let mut settled = false;
        for _ in 0..200 {
            if settled || s < 1e-11 {
                let (t, b) = active_sets(hull, &c, 2.0 * scale * (K as f64) * s);
                if t.len() * b.len() <= 36 || s < 1e-11 {
                    break;
                }
            }
            settled = zoom_step(hull, &mut c, &mut s, kind, &mut hint);
        }
        if let Some(r) = enumerate_near(hull, &c, 2.0 * (K as f64) * s, kind) {
            return Some(r);
        }
        s /= 4.0;
    }
    None
}

/// One step of the local search on a (2K+1)² tangent-plane grid of spacing
/// `s` around `c`. Extrema: pattern search (move to the patch's extreme; halve
/// `s` when that is the centre). Saddles: move to the discrete saddle nearest
/// to the centre and halve `s`. Returns whether `c` was already the best
/// point at this scale (settled).
fn zoom_step(
    hull: &ConvexSupport,
    c: &mut Vector3<f64>,
    s: &mut f64,
    kind: CriticalKind,
    hint: &mut [usize; 2],
) -> bool {
    const K: i32 = 4;
    let (e1, e2) = tangent_basis(c);
    let w = (2 * K + 1) as usize;
    let idx = |i: i32, j: i32| ((j + K) as usize) * w + (i + K) as usize;
    let mut hv = vec![0.0; w * w];
    let mut pts = vec![Vector3::zeros(); w * w];
    for j in -K..=K {
        for i in -K..=K {
            let k = idx(i, j);
            pts[k] = (*c + e1 * (i as f64 * *s) + e2 * (j as f64 * *s)).normalize();
            hv[k] = hull.height_m(&pts[k], hint);
        }
    }
    let centre = idx(0, 0);
    match kind {
        CriticalKind::Max | CriticalKind::Min => {
            let better = |a: usize, b: usize| {
                if kind == CriticalKind::Max {
                    higher(&hv, a, b)
                } else {
                    higher(&hv, b, a)
                }
            };
            // Prefer the centre on ties (h equal): compare values first.
            let mut best = centre;
            for k in 0..w * w {
                if hv[k] != hv[best] && better(k, best) {
                    best = k;
                }
            }
            if best == centre {
                *s /= 2.0;
                true
            } else {
                *c = pts[best];
                false
            }
        }
        _ => {
            const RING: [(i32, i32); 6] = [(1, 0), (1, 1), (0, 1), (-1, 0), (-1, -1), (0, -1)];
            let mut best: Option<(i32, usize)> = None;
            for j in 1 - K..K {
                for i in 1 - K..K {
                    let k = idx(i, j);
                    let ring = RING
                        .iter()
                        .map(|&(di, dj)| higher(&hv, idx(i + di, j + dj), k));
                    if let Some((kd, _)) = classify_ring(ring) {
                        if kd == kind {
                            let d = i * i + j * j;
                            if best.is_none_or(|(bd, _)| d < bd) {
                                best = Some((d, k));
                            }
                        }
                    }
                }
            }
            let settled = matches!(best, Some((0, _)));
            if let Some((_, k)) = best {
                *c = pts[k];
            }
            *s /= 2.0;
            settled
        }
    }
}

/// The exact critical point of `kind` nearest to `c` (within 2ρ) among the
/// configurations of the hull vertices nearly active within angle ρ of c.
fn enumerate_near(
    hull: &ConvexSupport,
    c: &Vector3<f64>,
    rho: f64,
    kind: CriticalKind,
) -> Option<Vector3<f64>> {
    let scale = hull.radius_m;
    let c = *c;
    let (t, b) = active_sets(hull, &c, 2.0 * scale * rho + 1e-12 * scale);
    let mut best: Option<(f64, Vector3<f64>)> = None;
    let mut consider = |r: Vector3<f64>| {
        let n = r.norm();
        if !n.is_finite() || n <= 0.0 {
            return;
        }
        let r = r / n;
        let ang = angle_between(&r, &c);
        if ang > 2.0 * rho + 1e-9 {
            return;
        }
        if best.is_some_and(|(a, _)| a <= ang) {
            return;
        }
        if classify_exact(hull, &r) == Some(kind) {
            best = Some((ang, r));
        }
    };
    let in_t = |i: usize| t.binary_search(&i).is_ok();
    let in_b = |i: usize| b.binary_search(&i).is_ok();
    // Hull edges with both ends in a cap, and faces with all corners in it.
    let cap_edges = |set: &[usize], inside: &dyn Fn(usize) -> bool| -> Vec<[usize; 2]> {
        let mut e = Vec::new();
        for &a in set {
            for &bb in hull.neighbours(a) {
                if a < bb && inside(bb) {
                    e.push([a, bb]);
                }
            }
        }
        e.sort_unstable();
        e
    };
    let cap_faces = |set: &[usize], inside: &dyn Fn(usize) -> bool| -> Vec<usize> {
        let mut f: Vec<usize> = set
            .iter()
            .flat_map(|&a| hull.faces_of(a).iter().copied())
            .filter(|&k| hull.faces[k].iter().all(|&i| inside(i)))
            .collect();
        f.sort_unstable();
        f.dedup();
        f
    };
    let pts = &hull.points;
    match kind {
        CriticalKind::Max => {
            for &a in &t {
                for &bb in &b {
                    consider(pts[a] - pts[bb]);
                }
            }
        }
        CriticalKind::Saddle => {
            let mut edges = cap_edges(&t, &in_t);
            edges.extend(cap_edges(&b, &in_b));
            edges.sort_unstable();
            edges.dedup();
            for e in &edges {
                let (p0, d) = (pts[e[0]], pts[e[1]] - pts[e[0]]);
                let foot = |w: &Vector3<f64>| p0 + d * ((w - p0).dot(&d) / d.dot(&d));
                if in_t(e[0]) && in_t(e[1]) {
                    for &w in &b {
                        consider(foot(&pts[w]) - pts[w]);
                    }
                }
                if in_b(e[0]) && in_b(e[1]) {
                    for &a in &t {
                        consider(pts[a] - foot(&pts[a]));
                    }
                }
            }
        }
        CriticalKind::Min => {
            let mut faces = cap_faces(&t, &in_t);
            faces.extend(cap_faces(&b, &in_b));
            faces.sort_unstable();
            faces.dedup();
            for &k in &faces {
                let (f, n) = (&hull.faces[k], &hull.normals[k]);
                if f.iter().all(|&i| in_t(i)) {
                    consider(*n);
                }
                if f.iter().all(|&i| in_b(i)) {
                    consider(-n);
                }
            }
            let te = cap_edges(&t, &in_t);
            let be = cap_edges(&b, &in_b);
            for e1 in &te {
                let d1 = pts[e1[1]] - pts[e1[0]];
                for e2 in &be {
                    let d2 = pts[e2[1]] - pts[e2[0]];
                    let x = d1.cross(&d2);
                    if x.norm() > 1e-12 * d1.norm() * d2.norm() {
                        let sgn = x.dot(&(pts[e1[0]] - pts[e2[0]])).signum();
                        consider(x * sgn);
                    }
                }
            }
        }
        CriticalKind::Extra => {}
    }
    best.map(|(_, r)| r)
}

/// Hull vertices within `delta` of the top (max v·r) and bottom (min v·r),
/// each sorted by index: two caps found by graph search
/// ([`ConvexSupport::cap`]), so the cost follows the cap size.
fn active_sets(hull: &ConvexSupport, r: &Vector3<f64>, delta: f64) -> (Vec<usize>, Vec<usize>) {
    let (mut h0, mut h1) = (0usize, 0usize);
    let (mut t, _) = hull.cap(r, delta, &mut h0);
    let (mut b, _) = hull.cap(&(-r), delta, &mut h1);
    t.sort_unstable();
    b.sort_unstable();
    (t, b)
}

fn tangent_basis(c: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if c.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = c.cross(&a).normalize();
    let e2 = c.cross(&e1);
    (e1, e2)
}

/// Exact classification of direction `r` (unit): Some(kind) when r is a
/// critical point of h_p (h_p(r)·r lies in the face of D supporting r),
/// with kind from that face's dimension; None otherwise.
pub fn classify_exact(hull: &ConvexSupport, r: &Vector3<f64>) -> Option<CriticalKind> {
    let tol = 1e-9 * hull.radius_m;
    let (t, b) = active_sets(hull, r, tol);
    let (e1, e2) = tangent_basis(r);
    let mut pts2: Vec<[f64; 2]> = Vec::with_capacity(t.len() * b.len());
    for &i in &t {
        for &j in &b {
            let d = hull.points[i] - hull.points[j];
            pts2.push([d.dot(&e1), d.dot(&e2)]);
        }
    }
    // Affine dimension of the projected face and whether it contains 0.
    let p0 = pts2[0];
    let far = pts2
        .iter()
        .copied()
        .max_by(|a, c| dist2(a, &p0).total_cmp(&dist2(c, &p0)))
        .unwrap_or(p0);
    if dist2(&far, &p0).sqrt() <= tol {
        return (dist2(&p0, &[0.0, 0.0]).sqrt() <= 10.0 * tol).then_some(CriticalKind::Max);
    }
    let u = [far[0] - p0[0], far[1] - p0[1]];
    let ul = (u[0] * u[0] + u[1] * u[1]).sqrt();
    let u = [u[0] / ul, u[1] / ul];
    let off = |p: &[f64; 2]| (p[0] - p0[0]) * (-u[1]) + (p[1] - p0[1]) * u[0];
    let max_off = pts2.iter().map(|p| off(p).abs()).fold(0.0, f64::max);
    if max_off <= tol {
        // Segment: 0 on the line and between the ends.
        let o = off(&[0.0, 0.0]);
        let along = |p: &[f64; 2]| p[0] * u[0] + p[1] * u[1];
        let lo = pts2.iter().map(along).fold(f64::INFINITY, f64::min);
        let hi = pts2.iter().map(along).fold(f64::NEG_INFINITY, f64::max);
        let z = along(&[0.0, 0.0]);
        return (o.abs() <= 10.0 * tol && z >= lo - 10.0 * tol && z <= hi + 10.0 * tol)
            .then_some(CriticalKind::Saddle);
    }
    // Polygon: 0 inside the 2-D convex hull (monotone chain).
    let hull2 = convex_hull_2d(&mut pts2);
    let n = hull2.len();
    let inside = (0..n).all(|k| {
        let a = hull2[k];
        let c = hull2[(k + 1) % n];
        let ex = [c[0] - a[0], c[1] - a[1]];
        let len = (ex[0] * ex[0] + ex[1] * ex[1]).sqrt();
        // Signed distance of 0 from the edge line (positive inside for CCW).
        (ex[0] * (-a[1]) - ex[1] * (-a[0])) / len >= -10.0 * tol
    });
    inside.then_some(CriticalKind::Min)
}

fn dist2(a: &[f64; 2], b: &[f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// Counter-clockwise convex hull of 2-D points (Andrew's monotone chain).
fn convex_hull_2d(p: &mut [[f64; 2]]) -> Vec<[f64; 2]> {
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: &[f64; 2], a: &[f64; 2], b: &[f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(p.len() + 1);
    for pass in 0..2 {
        let start = h.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for q in iter {
            while h.len() >= start + 2 && cross(&h[h.len() - 2], &h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(*q);
        }
        h.pop();
    }
    h
}

/// Every critical point of h_p by exhaustive enumeration of the
/// configurations of the hull (all vertex pairs, edge–vertex pairs, faces
/// and edge pairs), each verified by [`classify_exact`]; one member of each
/// antipodal pair (canonical sign), de-duplicated. O(E²·V): a reference for
/// small hulls (tests), not for large meshes.
pub fn exhaustive_critical_points(hull: &ConvexSupport) -> Vec<(Vector3<f64>, CriticalKind)> {
    let pts = &hull.points;
    let mut out: Vec<(Vector3<f64>, CriticalKind)> = Vec::new();
    let mut consider = |r: Vector3<f64>, want: CriticalKind| {
        let n = r.norm();
        if !n.is_finite() || n <= 0.0 {
            return;
        }
        let r = canonical_sign(r / n);
        if out.iter().any(|(q, _)| angle_between(q, &r) < 1e-7) {
            return;
        }
        if classify_exact(hull, &r) == Some(want) {
            out.push((r, want));
        }
    };
    for a in 0..pts.len() {
        for b in a + 1..pts.len() {
            consider(pts[a] - pts[b], CriticalKind::Max);
        }
    }
    for e in &hull.edges {
        let (p0, d) = (pts[e[0]], pts[e[1]] - pts[e[0]]);
        for w in pts {
            let foot = p0 + d * ((w - p0).dot(&d) / d.dot(&d));
            consider(foot - w, CriticalKind::Saddle);
        }
    }
    for n in &hull.normals {
        consider(*n, CriticalKind::Min);
    }
    for (k, e1) in hull.edges.iter().enumerate() {
        let d1 = pts[e1[1]] - pts[e1[0]];
        for e2 in &hull.edges[k + 1..] {
            let d2 = pts[e2[1]] - pts[e2[0]];
            let x = d1.cross(&d2);
            if x.norm() > 1e-12 * d1.norm() * d2.norm() {
                consider(x, CriticalKind::Min);
            }
        }
    }
    out
}

/// Threshold of the persistence simplification ([`SupportOptions::persistence`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Persistence {
    /// The default rule: no threshold for hulls small enough for the exact
    /// enumeration ([`Persistence::AUTO_EXACT_MAX_VERTICES`]: a designed
    /// polytope whose every critical point is a contact configuration of
    /// its few vertices), 0.5 % of max h_p for larger hulls (scans and
    /// finely meshed grains, whose facets and noise make critical pairs of
    /// smaller persistence).
    Auto,
    /// Absolute threshold, m.
    Metres(f64),
    /// Fraction of the largest particle height max h_p (0.01 = 1 %).
    FractionOfHeight(f64),
}

impl Persistence {
    /// The default, [`Persistence::Auto`]. The example particle keeps its
    /// exact 25 pairs under it (its smallest grid pair has a persistence of
    /// 0.14 µm, 0.003 % of max h_p: any fixed threshold that keeps it would
    /// leave the facet and noise pairs of scans to the budget alone).
    pub const DEFAULT: Persistence = Persistence::Auto;
    /// Hulls with at most this many vertices get no threshold under
    /// [`Persistence::Auto`] (the default exact-enumeration limit).
    pub const AUTO_EXACT_MAX_VERTICES: usize = 300;
    /// Threshold of [`Persistence::Auto`] for large hulls, fraction of max h_p.
    pub const AUTO_FRACTION: f64 = 5e-3;

    /// The threshold in metres for a particle of largest height `h_max_m`
    /// whose hull is (`small_hull`) or is not in the exact-enumeration range.
    pub fn metres(self, h_max_m: f64, small_hull: bool) -> f64 {
        match self {
            Persistence::Auto if small_hull => 0.0,
            Persistence::Auto => Self::AUTO_FRACTION * h_max_m,
            Persistence::Metres(m) => m,
            Persistence::FractionOfHeight(f) => f * h_max_m,
        }
    }

    /// Parses "auto", "0.5%" (of max h_p), "20um" / "20µm", "0.02mm" or "2e-5m".
    pub fn parse(s: &str) -> Result<Persistence, String> {
        let t = s.trim();
        if t == "auto" {
            return Ok(Persistence::Auto);
        }
        let (num, scale, rel) = if let Some(v) = t.strip_suffix('%') {
            (v, 1e-2, true)
        } else if let Some(v) = t.strip_suffix("um").or_else(|| t.strip_suffix("µm")) {
            (v, 1e-6, false)
        } else if let Some(v) = t.strip_suffix("mm") {
            (v, 1e-3, false)
        } else if let Some(v) = t.strip_suffix('m') {
            (v, 1.0, false)
        } else {
            return Err(format!(
                "persistence threshold {s:?}: give \"auto\" or a value with a unit, e.g. \
                 \"0.5%\" (of the largest particle height), \"5um\", \"0.005mm\" or \"5e-6m\""
            ));
        };
        let v: f64 = num
            .trim()
            .parse()
            .map_err(|_| format!("persistence threshold {s:?}: {num:?} is not a number"))?;
        let range = if rel {
            crate::ranges::PERSISTENCE_PERCENT
        } else {
            crate::ranges::PERSISTENCE_M
        };
        let check = if rel { v } else { v * scale };
        if !range.contains(check) {
            return Err(format!(
                "persistence threshold {s:?} is outside the allowed range {range}"
            ));
        }
        Ok(if rel {
            Persistence::FractionOfHeight(v * scale)
        } else {
            Persistence::Metres(v * scale)
        })
    }
}

impl std::fmt::Display for Persistence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Persistence::Auto => write!(f, "auto"),
            Persistence::Metres(m) => write!(f, "{}um", m * 1e6),
            Persistence::FractionOfHeight(x) => write!(f, "{}%", x * 100.0),
        }
    }
}

/// One critical pair cancelled by the persistence simplification: an
/// extremum and the saddle where its basin (minimum) or peak (maximum)
/// merges with an older one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CancelledPair {
    /// Kind of the extremum (max or min).
    pub kind: CriticalKind,
    /// Sample direction of the extremum (one member of its antipodal pair).
    pub extremum_r: Vector3<f64>,
    /// Sample direction of the saddle.
    pub saddle_r: Vector3<f64>,
    /// |h_p(extremum) − h_p(saddle)|, m.
    pub persistence_m: f64,
}

/// What the persistence simplification did (see the module docs).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Simplification {
    /// Requested threshold, m.
    pub threshold_m: f64,
    /// Effective threshold, m: the requested one, or larger when the
    /// orientation budget forced more cancellations (every cancelled pair
    /// has persistence ≤ this).
    pub effective_threshold_m: f64,
    /// Orientation budget (antipodal pairs of critical points).
    pub max_pairs: usize,
    /// Whether the budget (not the threshold) set the effective threshold.
    pub budget_bound: bool,
    /// Critical antipodal pairs (max, min, saddle) on the sample grid before.
    pub before: [usize; 3],
    /// The same after simplification.
    pub after: [usize; 3],
    /// The cancelled pairs, by increasing persistence.
    pub cancelled: Vec<CancelledPair>,
    /// Largest persistence cancelled, m: the sup-norm distance of the
    /// simplified height function from h_p is at most this.
    pub largest_cancelled_m: f64,
    /// Smallest persistence kept, m (infinite if none was paired).
    pub smallest_kept_m: f64,
}

/// What the persistence simplification cost, in the terms `tribo
/// fe-prepare` and a scene report it: the grid critical pairs found, how
/// many were kept and merged, and the largest h_p error the merging costs
/// (the largest persistence cancelled bounds the sup-norm distance of the
/// simplified height function from h_p), in metres and as a fraction of
/// max h_p.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimplificationReport {
    /// The threshold as given (`auto`, `0.5%`, `5um`).
    pub persistence: String,
    /// Requested threshold, m.
    pub threshold_m: f64,
    /// Effective threshold, m (raised by the budget where `budget_bound`).
    pub effective_threshold_m: f64,
    /// Orientation budget, antipodal pairs.
    pub max_pairs: usize,
    /// Whether the budget (not the threshold) set the effective threshold.
    pub budget_bound: bool,
    /// Critical antipodal pairs found on the sample grid (max + min + saddle).
    pub pairs_found: usize,
    /// Critical antipodal pairs kept on the grid after simplification.
    pub pairs_kept: usize,
    /// Extremum–saddle pairs merged (cancelled).
    pub pairs_merged: usize,
    /// Antipodal pairs of the final orientation set (critical points after
    /// refinement, extras not counted): 2 FE jobs each side, 4 per pair.
    pub orientation_pairs: usize,
    /// Largest h_p error the merging costs, m (the largest persistence
    /// cancelled; 0 when nothing was merged).
    pub largest_h_p_error_m: f64,
    /// The same as a fraction of max h_p (0.01 = 1 %).
    pub largest_h_p_error_fraction: f64,
    /// Largest h_p interpolation error of the final set over the sample
    /// grid, m (None when the set cannot be triangulated).
    pub h_p_interpolation_error_m: Option<f64>,
}

impl SimplificationReport {
    /// The report of a search ([`support_orientations_with`]) run with
    /// threshold `persistence`.
    pub fn new(set: &OrientationSet, stats: &SupportStats, persistence: Persistence) -> Self {
        let s = &stats.simplification;
        let critical = set.orientations.len() - set.n_extra;
        SimplificationReport {
            persistence: persistence.to_string(),
            threshold_m: s.threshold_m,
            effective_threshold_m: s.effective_threshold_m,
            max_pairs: s.max_pairs,
            budget_bound: s.budget_bound,
            pairs_found: s.before.iter().sum(),
            pairs_kept: s.after.iter().sum(),
            pairs_merged: s.cancelled.len(),
            orientation_pairs: critical / 2,
            largest_h_p_error_m: s.largest_cancelled_m,
            largest_h_p_error_fraction: if set.h_max_m > 0.0 {
                s.largest_cancelled_m / set.h_max_m
            } else {
                0.0
            },
            h_p_interpolation_error_m: stats
                .h_p_interp_error_m
                .is_finite()
                .then_some(stats.h_p_interp_error_m),
        }
    }

    /// One line for the terminal.
    pub fn summary_line(&self) -> String {
        format!(
            "support simplification (persistence {}{}, budget {} pairs): {} critical pairs found, \
             {} kept, {} merged; largest h_p error {:.3} µm ({:.4} % of max h_p); \
             {} orientation pairs",
            self.persistence,
            if self.budget_bound {
                format!(
                    ", raised to {:.3} µm by the budget",
                    self.effective_threshold_m * 1e6
                )
            } else {
                String::new()
            },
            self.max_pairs,
            self.pairs_found,
            self.pairs_kept,
            self.pairs_merged,
            self.largest_h_p_error_m * 1e6,
            self.largest_h_p_error_fraction * 100.0,
            self.orientation_pairs
        )
    }
}

/// A persistence pair on the antipodal quotient of the sample grid: an
/// extremum class and the saddle class that kills it.
#[derive(Debug, Clone, Copy)]
struct QPair {
    kind: CriticalKind,
    extremum: usize,
    saddle: usize,
    persistence: f64,
}

/// Persistence pairs of the sampled h_p on the projective plane (the grid
/// modulo r ~ −r; class k holds samples 2k and 2k + 1): union–find over the
/// sublevel sets in the order (h, k) pairs every minimum but the oldest
/// with the saddle where its component merges into an older one (elder
/// rule), and the same over the superlevel sets pairs the maxima. On the
/// projective plane #max − #saddle + #min = 1 per class, so one saddle
/// unit stays unpaired besides the global minimum and maximum.
fn quotient_persistence_pairs(grid: &SphereGrid, h: &[f64]) -> Vec<QPair> {
    let m = grid.points.len() / 2;
    let hq: Vec<f64> = (0..m).map(|k| h[2 * k]).collect();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| hq[a].total_cmp(&hq[b]).then(a.cmp(&b)));
    let mut rank = vec![0usize; m];
    for (r, &k) in order.iter().enumerate() {
        rank[k] = r;
    }
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let mut pairs = Vec::new();
    for ascending in [true, false] {
        let mut parent: Vec<usize> = (0..m).collect();
        // birth[root]: the class where the component was born.
        let birth: Vec<usize> = (0..m).collect();
        let mut done = vec![false; m];
        let seq: Box<dyn Iterator<Item = &usize>> = if ascending {
            Box::new(order.iter())
        } else {
            Box::new(order.iter().rev())
        };
        // "older" = born more extreme: lower rank ascending, higher descending.
        let older = |a: usize, b: usize| {
            if ascending {
                rank[a] < rank[b]
            } else {
                rank[a] > rank[b]
            }
        };
        for &v in seq {
            let mut roots: Vec<usize> = Vec::new();
            for &j in grid.ring(2 * v) {
                let u = j >> 1;
                if done[u] {
                    let r = find(&mut parent, u);
                    if !roots.contains(&r) {
                        roots.push(r);
                    }
                }
            }
            done[v] = true;
            if roots.is_empty() {
                continue;
            }
            let mut keep = roots[0];
            for &r in &roots[1..] {
                if older(birth[r], birth[keep]) {
                    keep = r;
                }
            }
            for &r in &roots {
                if r != keep {
                    let e = birth[r];
                    pairs.push(QPair {
                        kind: if ascending {
                            CriticalKind::Min
                        } else {
                            CriticalKind::Max
                        },
                        extremum: e,
                        saddle: v,
                        persistence: (hq[v] - hq[e]).abs(),
                    });
                    parent[r] = keep;
                }
            }
            parent[v] = keep;
        }
    }
    pairs.sort_by(|a, b| a.persistence.total_cmp(&b.persistence));
    pairs
}

/// Cancels the persistence pairs below `threshold_m`, then more (in order of
/// persistence) while more than `max_pairs` critical classes remain.
/// `detections` are the grid detections (sample, kind, multiplicity) of both
/// members of each antipodal pair; returns the surviving ones (saddle
/// multiplicities reduced by their cancelled units) and the report.
fn simplify(
    grid: &SphereGrid,
    h: &[f64],
    detections: Vec<(usize, CriticalKind, usize)>,
    threshold_m: f64,
    max_pairs: usize,
) -> (Vec<(usize, CriticalKind, usize)>, Simplification) {
    use std::collections::HashMap;
    let mut units: HashMap<(usize, CriticalKind), usize> = HashMap::new();
    for &(i, kind, mult) in &detections {
        if i % 2 == 0 {
            units.insert((i >> 1, kind), mult);
        }
    }
    let count = |u: &HashMap<(usize, CriticalKind), usize>| {
        let mut c = [0usize; 3];
        for (&(_, k), &n) in u {
            if n > 0 {
                c[match k {
                    CriticalKind::Max => 0,
                    CriticalKind::Min => 1,
                    _ => 2,
                }] += 1;
            }
        }
        c
    };
    let before = count(&units);
    let mut live = before.iter().sum::<usize>();
    let pairs = quotient_persistence_pairs(grid, h);
    let mut cancelled = Vec::new();
    let mut effective = threshold_m;
    let mut budget_bound = false;
    let mut smallest_kept = f64::INFINITY;
    for p in &pairs {
        let over_budget = live > max_pairs;
        if p.persistence >= threshold_m && !over_budget {
            smallest_kept = p.persistence;
            break;
        }
        let (Some(&ne), Some(&ns)) = (
            units.get(&(p.extremum, p.kind)),
            units.get(&(p.saddle, CriticalKind::Saddle)),
        ) else {
            continue;
        };
        if ne == 0 || ns == 0 {
            continue;
        }
        if p.persistence >= threshold_m {
            budget_bound = true;
            effective = p.persistence;
        }
        units.insert((p.extremum, p.kind), 0);
        live -= 1;
        units.insert((p.saddle, CriticalKind::Saddle), ns - 1);
        if ns == 1 {
            live -= 1;
        }
        cancelled.push(CancelledPair {
            kind: p.kind,
            extremum_r: grid.points[2 * p.extremum],
            saddle_r: grid.points[2 * p.saddle],
            persistence_m: p.persistence,
        });
    }
    let after = count(&units);
    let kept = detections
        .into_iter()
        .filter_map(|(i, kind, _)| {
            let n = units.get(&(i >> 1, kind)).copied().unwrap_or(0);
            (n > 0).then_some((i, kind, n))
        })
        .collect();
    let largest = cancelled
        .iter()
        .map(|c| c.persistence_m)
        .fold(0.0, f64::max);
    (
        kept,
        Simplification {
            threshold_m,
            effective_threshold_m: if budget_bound { effective } else { threshold_m },
            max_pairs,
            budget_bound,
            before,
            after,
            cancelled,
            largest_cancelled_m: largest,
            smallest_kept_m: smallest_kept,
        },
    )
}
