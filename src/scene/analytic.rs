//! Analytic curve libraries for scenes with `library = "analytic"` —
//! **never an FE result**: every library built here has
//! `provenance.source = "analytic"` and says so in its description, and
//! `tribo run` labels its outputs with it.
//!
//! The contact model is that of [`crate::curves::analytic`] (Hertz blended
//! with a Tabor plastic cap), evaluated with the scene's materials and
//! effects: without `plasticity` both bodies are elastic (yield stress ∞,
//! pure Hertz); without `hardening` the steel is perfectly plastic at A.
//!
//! Local radii of curvature of a mesh particle's faces come from a
//! least-squares paraboloid through the vertices near the support point:
//! for direction d with support value s = max_v v·d, the vertices with
//! depth δ_v = s − v·d below a cap depth δ_cap and lateral distance ρ_v
//! give `R = Σρ⁴ / (2·Σδρ²)` (the fit δ = ρ²/(2R) through the support
//! point). The cap depth starts at 2 % of h_p(d) and doubles until at least
//! six vertices (besides the extreme one) lie in it. For a sphere this
//! returns its radius up to the facet error.

use super::{Effect, EffectSet, MaterialsSpec};
use crate::curves::analytic::AnalyticMaterial;
use crate::curves::{CurveError, CurveLibrary, OrientationCurve, Provenance, FORMAT};
#[cfg(test)]
use crate::particle::shapes::icosphere;
use nalgebra::{Point3, Vector3};

/// One support orientation for the analytic model.
#[derive(Debug, Clone, PartialEq)]
pub struct Support {
    /// Orientation vector, body frame (unit).
    pub r_body: Vector3<f64>,
    /// `max`, `min`, `saddle` or `extra`.
    pub kind: String,
    /// Particle height h_p(r), m.
    pub h_p_m: f64,
    /// Radius of the face along −r (presses the copper disc), m.
    pub radius_bottom_m: f64,
    /// Radius of the face along +r (presses the steel specimen), m.
    pub radius_top_m: f64,
}

/// The (disc, specimen) analytic materials of a scene's materials and
/// effects (module docs).
pub fn analytic_materials(
    m: &MaterialsSpec,
    effects: &EffectSet,
) -> (AnalyticMaterial, AnalyticMaterial) {
    let plastic = effects.contains(Effect::Plasticity);
    let hardening = plastic && effects.contains(Effect::Hardening);
    let disc = AnalyticMaterial {
        youngs_modulus_pa: m.disc.youngs_modulus_pa,
        poisson: m.disc.poisson,
        yield_a_pa: if plastic {
            m.disc.yield_stress_pa
        } else {
            f64::INFINITY
        },
        hardening_b_pa: 0.0,
        hardening_n: 1.0,
    };
    let spec = AnalyticMaterial {
        youngs_modulus_pa: m.specimen.youngs_modulus_pa,
        poisson: m.specimen.poisson,
        yield_a_pa: if plastic {
            m.specimen.jc_a_pa
        } else {
            f64::INFINITY
        },
        hardening_b_pa: if hardening { m.specimen.jc_b_pa } else { 0.0 },
        hardening_n: if hardening { m.specimen.jc_n } else { 1.0 },
    };
    (disc, spec)
}

/// Local radius of curvature, m, of the mesh's face in direction `d`
/// (paraboloid fit, module docs).
pub fn face_radius_m(vertices_body_m: &[Point3<f64>], d: &Vector3<f64>) -> f64 {
    let d = d.normalize();
    // Orthonormal lateral axes (e1, e2) ⟂ d.
    let helper = if d.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = d.cross(&helper).normalize();
    let e2 = d.cross(&e1);
    let proj: Vec<f64> = vertices_body_m.iter().map(|v| v.coords.dot(&d)).collect();
    let s = proj.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let lo = proj.iter().copied().fold(f64::INFINITY, f64::min);
    let h_p = (s - lo).max(f64::MIN_POSITIVE);
    let mut cap = 0.02 * h_p;
    loop {
        // Least squares p = c0 + c1·u + c2·w − k·(u² + w²) over the cap.
        let mut ata = nalgebra::Matrix4::<f64>::zeros();
        let mut atb = nalgebra::Vector4::<f64>::zeros();
        let mut count = 0usize;
        for (v, &p) in vertices_body_m.iter().zip(&proj) {
            if s - p > cap {
                continue;
            }
            let (u, w) = (v.coords.dot(&e1), v.coords.dot(&e2));
            let row = nalgebra::Vector4::new(1.0, u, w, -(u * u + w * w));
            ata += row * row.transpose();
            atb += row * p;
            count += 1;
        }
        if count >= 7 {
            if let Some(c) = ata.lu().solve(&atb) {
                if c[3] > 0.0 && c[3].is_finite() {
                    return 1.0 / (2.0 * c[3]);
                }
            }
        }
        if cap >= h_p {
            return 0.5 * h_p;
        }
        cap *= 2.0;
    }
}

/// The support orientations of `particle` (the support set of docs/model.md §1.1 with
/// `extra_pairs` extra ± pairs) as `(r in the body frame, kind name, h_p in m)`,
/// the input of [`mesh_supports`]. A kind without a string name is `"extra"`.
pub fn support_orientation_list(
    particle: &crate::particle::Particle,
    extra_pairs: usize,
) -> Vec<(Vector3<f64>, String, f64)> {
    support_orientation_list_with(particle, extra_pairs, &Default::default())
}

/// [`support_orientation_list`] with a given support search (persistence
/// threshold, orientation budget: `[particle] persistence`, `max_pairs`).
pub fn support_orientation_list_with(
    particle: &crate::particle::Particle,
    extra_pairs: usize,
    opts: &crate::particle::support::SupportOptions,
) -> Vec<(Vector3<f64>, String, f64)> {
    crate::particle::support::support_orientations_with(particle, extra_pairs, opts)
        .0
        .orientations
        .iter()
        .map(|s| {
            let kind = serde_json::to_value(s.kind)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_else(|| "extra".into());
            (s.r_body, kind, s.h_p_m)
        })
        .collect()
}

/// Supports of a mesh particle: for each (r, kind, h_p) the radii of the
/// faces along −r and +r from [`face_radius_m`].
pub fn mesh_supports(
    vertices_body_m: &[Point3<f64>],
    orientations: &[(Vector3<f64>, String, f64)],
) -> Vec<Support> {
    orientations
        .iter()
        .map(|(r, kind, h_p)| Support {
            r_body: r.normalize(),
            kind: kind.clone(),
            h_p_m: *h_p,
            radius_bottom_m: face_radius_m(vertices_body_m, &(-r)),
            radius_top_m: face_radius_m(vertices_body_m, r),
        })
        .collect()
}

/// Supports of a sphere of radius `radius_m`: the 6 axis directions and the
/// 8 cube diagonals, all with h_p = 2R and both radii R.
pub fn sphere_supports(radius_m: f64) -> Vec<Support> {
    let mut v = Vec::with_capacity(14);
    for axis in 0..3 {
        for s in [1.0, -1.0] {
            let mut e = Vector3::zeros();
            e[axis] = s;
            v.push(e);
        }
    }
    for sx in [1.0, -1.0] {
        for sy in [1.0, -1.0] {
            for sz in [1.0, -1.0] {
                v.push(Vector3::new(sx, sy, sz).normalize());
            }
        }
    }
    v.into_iter()
        .map(|r| Support {
            r_body: r,
            kind: "extra".into(),
            h_p_m: 2.0 * radius_m,
            radius_bottom_m: radius_m,
            radius_top_m: radius_m,
        })
        .collect()
}

/// Builds an analytic library (Eq. 1 per orientation) with the given
/// materials on `force_grid_n`. `shape` describes the particle and the
/// radius model; it goes into the provenance with the word ANALYTIC.
pub fn library(
    supports: &[Support],
    disc: &AnalyticMaterial,
    specimen: &AnalyticMaterial,
    force_grid_n: &[f64],
    shape: &str,
    particle_hash: &str,
) -> Result<CurveLibrary, CurveError> {
    let orientations = supports
        .iter()
        .map(|s| {
            let dz1: Vec<f64> = force_grid_n
                .iter()
                .map(|&f| disc.depth_m(s.radius_bottom_m, f))
                .collect();
            let dz2: Vec<f64> = force_grid_n
                .iter()
                .map(|&f| specimen.depth_m(s.radius_top_m, f))
                .collect();
            let h_m = dz1.iter().zip(&dz2).map(|(a, b)| s.h_p_m - a - b).collect();
            OrientationCurve {
                r_body: [s.r_body.x, s.r_body.y, s.r_body.z],
                kind: s.kind.clone(),
                h_p_m: s.h_p_m,
                dz1_m: dz1,
                dz2_m: dz2,
                h_m,
            }
        })
        .collect();
    let describe = |m: &AnalyticMaterial| {
        if m.yield_a_pa.is_infinite() {
            format!("elastic E = {:e} Pa", m.youngs_modulus_pa)
        } else if m.hardening_b_pa > 0.0 {
            format!(
                "E = {:e} Pa, sigma_y = {:e} Pa + {:e} Pa eps^{}",
                m.youngs_modulus_pa, m.yield_a_pa, m.hardening_b_pa, m.hardening_n
            )
        } else {
            format!(
                "E = {:e} Pa, perfectly plastic sigma_y = {:e} Pa",
                m.youngs_modulus_pa, m.yield_a_pa
            )
        }
    };
    let lib = CurveLibrary {
        format: FORMAT.to_owned(),
        provenance: Provenance {
            source: "analytic".into(),
            description: format!(
                "ANALYTIC library (not an FE result): {shape}; Hertz blended with a Tabor \
                 plastic cap per face, disc {}, specimen {}; Eq. 1 h = h_p - dz1 - dz2",
                describe(disc),
                describe(specimen)
            ),
            particle_hash: particle_hash.into(),
            solver: "analytic hertz + plastic cap".into(),
            accuracy: "analytic".into(),
            tribo_version: env!("CARGO_PKG_VERSION").into(),
            wall_time_s: 0.0,
            details: serde_json::json!({
                "shape": shape,
                "radii_m": supports.iter().map(|s| [s.radius_bottom_m, s.radius_top_m]).collect::<Vec<_>>(),
            }),
        },
        force_grid_n: force_grid_n.to_vec(),
        orientations,
    };
    lib.validate("analytic scene library")?;
    Ok(lib)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn icosphere_is_closed_outward_and_on_the_sphere() {
        let (v, f) = icosphere(2e-3, 2);
        assert_eq!(v.len(), 162);
        assert_eq!(f.len(), 320);
        assert!(v.iter().all(|p| (p.coords.norm() - 2e-3).abs() < 1e-15));
        // Outward: the triangle normal points away from the centre; the
        // signed volume equals roughly the sphere's.
        let mut vol = 0.0;
        for t in &f {
            let [a, b, c] = t.map(|i| v[i as usize].coords);
            assert!((b - a).cross(&(c - a)).dot(&(a + b + c)) > 0.0);
            vol += a.dot(&b.cross(&c)) / 6.0;
        }
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 8e-9;
        assert!((vol / exact - 1.0).abs() < 0.05, "{vol} vs {exact}");
    }

    #[test]
    fn paraboloid_fit_recovers_a_sphere_radius() {
        let (v, _) = icosphere(1.5e-3, 4);
        for d in [Vector3::z(), Vector3::new(0.3, -0.5, 0.8)] {
            let r = face_radius_m(&v, &d);
            assert!((r / 1.5e-3 - 1.0).abs() < 0.05, "{r}");
        }
    }

    #[test]
    fn elastic_scene_materials_give_pure_hertz() {
        let (cu, _) = analytic_materials(&MaterialsSpec::default(), &EffectSet::none());
        let (r, d) = (1e-3_f64, 1e-6_f64);
        let e_star = 110e9 / (1.0 - 0.09);
        let hertz = 4.0 / 3.0 * e_star * r.sqrt() * d.powf(1.5);
        assert!((cu.force_n(r, d) / hertz - 1.0).abs() < 1e-12);
        // With plasticity the cap limits the force far below Hertz at 0.1 mm.
        let (cu_p, _) = analytic_materials(&MaterialsSpec::default(), &EffectSet::paper());
        assert!(cu_p.force_n(r, 1e-4) < 0.5 * cu.force_n(r, 1e-4));
    }
}
