//! Shape checks of a loaded mesh against what the model uses: dynamics,
//! topography and h_p see the convex hull, the FE height field sees the
//! mesh itself, so a mesh that is not one convex body is flagged. Checked:
//! the number of bodies (connected components of the triangle graph) and
//! the mesh volume against the hull volume. Self-intersections are not
//! detected (a self-intersecting surface usually shows as a volume
//! mismatch).

use super::{Particle, ParticleError};
use std::path::Path;

/// Relative volume deficit (V_hull − V_mesh)/V_hull above which a warning
/// is given: scan noise and small dents stay below it.
pub const NONCONVEX_WARN_REL: f64 = 0.01;
/// Relative volume deficit above which the mesh is refused unless the
/// hull is used explicitly (`--on-hull`).
pub const NONCONVEX_ERROR_REL: f64 = 0.10;

/// Volumes and body count of a particle mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeReport {
    /// Enclosed volume of the mesh, m³.
    pub mesh_volume_m3: f64,
    /// Volume of its convex hull, m³.
    pub hull_volume_m3: f64,
    /// Enclosed volume of each body (connected component), m³, largest first.
    pub body_volumes_m3: Vec<f64>,
}

impl ShapeReport {
    /// (V_hull − V_mesh)/V_hull.
    pub fn volume_deficit_rel(&self) -> f64 {
        (self.hull_volume_m3 - self.mesh_volume_m3) / self.hull_volume_m3
    }
}

impl Particle {
    /// Volumes of the mesh, its hull and its bodies.
    pub fn shape_report(&self) -> Result<ShapeReport, ParticleError> {
        let hull = self.convex_support()?;
        let hull_volume_m3: f64 = hull
            .faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| hull.points[i]);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum();
        // Bodies: union–find over the vertices of every triangle.
        let n = self.vertices_body_m.len();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        fn find(p: &mut [u32], mut i: u32) -> u32 {
            while p[i as usize] != i {
                p[i as usize] = p[p[i as usize] as usize];
                i = p[i as usize];
            }
            i
        }
        for t in &self.triangles {
            let r0 = find(&mut parent, t[0]);
            for &v in &t[1..] {
                let r = find(&mut parent, v);
                if r != r0 {
                    parent[r as usize] = r0;
                }
            }
        }
        let mut vol: std::collections::HashMap<u32, f64> = std::collections::HashMap::new();
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.vertices_body_m[i as usize].coords);
            *vol.entry(find(&mut parent, t[0])).or_default() += a.dot(&b.cross(&c)) / 6.0;
        }
        let mut body_volumes_m3: Vec<f64> = vol.into_values().collect();
        body_volumes_m3.sort_by(|a, b| b.total_cmp(a));
        Ok(ShapeReport {
            mesh_volume_m3: self.volume_m3(),
            hull_volume_m3,
            body_volumes_m3,
        })
    }

    /// The particle replaced by its convex hull (same name), as the
    /// dynamics and topography already see it.
    pub fn on_hull(&self) -> Result<Particle, ParticleError> {
        let hull = self.convex_support()?;
        let v = hull
            .points
            .iter()
            .map(|p| nalgebra::Point3::from(*p))
            .collect();
        let t = hull.faces.iter().map(|f| f.map(|i| i as u32)).collect();
        let (p, _) = Particle::from_indexed(&self.name, Path::new(&self.name), v, t)?;
        Ok(p)
    }

    /// The shape policy of the loaders: a mesh of more than one body or
    /// with a volume deficit above [`NONCONVEX_ERROR_REL`] against its
    /// hull is an error naming the volumes, unless `on_hull` (then the hull
    /// replaces it, with a warning); a deficit above
    /// [`NONCONVEX_WARN_REL`] is a warning. `path` names the file and
    /// `flag` the option that selects the hull. Returns the particle to use
    /// and the warnings.
    pub fn checked_shape(
        self,
        path: &Path,
        on_hull: bool,
        flag: &str,
    ) -> Result<(Particle, Vec<String>), ParticleError> {
        let r = self.shape_report()?;
        let deficit = r.volume_deficit_rel();
        let bodies = r.body_volumes_m3.len();
        let what = format!(
            "mesh volume {:.4e} m³, convex-hull volume {:.4e} m³ ({:.2} % less), {} bod{}{}",
            r.mesh_volume_m3,
            r.hull_volume_m3,
            100.0 * deficit,
            bodies,
            if bodies == 1 { "y" } else { "ies" },
            if bodies > 1 {
                format!(
                    " (volumes {})",
                    r.body_volumes_m3
                        .iter()
                        .map(|v| format!("{v:.3e} m³"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            } else {
                String::new()
            }
        );
        let bad = bodies > 1 || deficit > NONCONVEX_ERROR_REL;
        if bad && !on_hull {
            return Err(ParticleError::NotOneConvexBody {
                path: path.to_path_buf(),
                what,
                flag: flag.to_string(),
            });
        }
        if on_hull && (bad || deficit > 1e-9) {
            let hull = self.on_hull()?;
            let w = format!(
                "{}: {what}; using its convex hull ({flag}): {} vertices, {} triangles",
                path.display(),
                hull.vertices_body_m.len(),
                hull.triangles.len()
            );
            return Ok((hull, vec![w]));
        }
        let mut warnings = Vec::new();
        if deficit > NONCONVEX_WARN_REL {
            warnings.push(format!(
                "{}: the mesh is not convex: {what}; h_p, the dynamics and the topography use \
                 the hull, the FE height field the mesh (pass {flag} to use the hull throughout)",
                path.display()
            ));
        }
        Ok((self, warnings))
    }
}
