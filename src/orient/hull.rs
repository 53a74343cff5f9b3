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
/// that are not hull vertices are simply unused). The orientation returned
/// by parry is passed on unchanged (callers that rely on it re-orient
/// against an interior point). Exact duplicates in the input are allowed;
/// they map to the first occurrence.
pub fn convex_hull_indexed(points: &[Vector3<f64>]) -> Result<Vec<[u32; 3]>, HullError> {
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
