//! Accuracy levels of the FE jobs (docs/model.md §4, "what accuracy costs in
//! time"): mesh size and grading, block size, load steps, penalty and
//! Newton tolerance as functions of the contact radius expected at the
//! target force.
//!
//! All lengths scale with the expected contact radius `a` (Tabor estimate,
//! [`expected_contact_radius_m`]): the block is a few `a` wide (about
//! 6 a: docs/validation/fe-steps.md), the element size at the first contact point is a fraction of `a`
//! and grows linearly with the distance from it (`h_fine + grading·ρ`),
//! which both resolves the small contacts of the first steps and keeps the
//! DOF count nearly independent of `a`. The size at the first contact point
//! is also capped by a fraction of the contact radius at [`SMALL_FORCE_N`]
//! (Tabor), so that the small-force end of the curve, where a loaded
//! particle works, is resolved: in 3-D the graded zone's element count grows
//! only with ln(1/h_fine), but with the cube of 1/grading.
//!
//! Load steps: the first increment is set by the caller from the indenter's
//! shape (half the depth at which the footprint reaches the Tabor area at
//! [`SMALL_FORCE_N`]), and every increment is at most `max_step_per_depth`
//! times the depth reached (then at most `depth_max / n_steps`): the
//! backward-Euler return map errs to first order in the relative increment
//! (docs/validation/fe-sphere-reference.md).

use crate::fe::job::{Control, Material, MeshSpec};
use serde::{Deserialize, Serialize};

/// How accurately (and expensively) a curve is computed.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum AccuracyLevel {
    /// Coarse mesh (≈ 6k P2 DOFs), 32 load steps: for trying out a
    /// particle and for large libraries.
    Draft,
    /// ≈ 13k DOFs, 64 load steps.
    Standard,
    /// ≈ 28k DOFs, 128 load steps: the reference of the accuracy ladder. The
    /// three levels refine the near field by the same factor 1.5 (h_fine
    /// and grading), so that Richardson extrapolation applies.
    Fine,
}

/// Penalty stiffness of every level in units of E/h, with h the graded
/// element size at the contact point: an elastic Hertz contact is then
/// within 0.5 % of the fixed-base solution at a = 5 h_fine (10 gives
/// −1.6 %), at 1.1× the Newton iterations of 10 (docs/validation/fe-route.md).
pub const PENALTY_FACTOR: f64 = 20.0;

impl AccuracyLevel {
    /// All levels, coarsest first.
    pub const ALL: [AccuracyLevel; 3] = [
        AccuracyLevel::Draft,
        AccuracyLevel::Standard,
        AccuracyLevel::Fine,
    ];

    /// Lower-case name (`draft`, `standard`, `fine`).
    pub fn name(self) -> &'static str {
        match self {
            AccuracyLevel::Draft => "draft",
            AccuracyLevel::Standard => "standard",
            AccuracyLevel::Fine => "fine",
        }
    }

    /// The knobs of this level (dimensionless, in units of the contact radius).
    pub fn params(self) -> LevelParams {
        match self {
            AccuracyLevel::Draft => LevelParams {
                h_fine_per_a: 1.0 / 6.0,
                h_fine_per_a_small: 0.5,
                max_step_per_depth: 0.25,
                grading: 0.45,
                h_max_per_a: 2.0,
                cover_cells: 600,
                half_width_per_a: 6.0,
                depth_per_a: 6.0,
                n_steps: 32,
                penalty_factor: PENALTY_FACTOR,
                newton_rtol: 1e-5,
                max_newton_its: 30,
                max_cutbacks: 5,
            },
            AccuracyLevel::Standard => LevelParams {
                h_fine_per_a: 1.0 / 9.0,
                h_fine_per_a_small: 0.35,
                max_step_per_depth: 0.125,
                grading: 0.3,
                h_max_per_a: 1.5,
                cover_cells: 1350,
                half_width_per_a: 6.0,
                depth_per_a: 6.0,
                n_steps: 64,
                penalty_factor: PENALTY_FACTOR,
                newton_rtol: 1e-6,
                max_newton_its: 30,
                max_cutbacks: 6,
            },
            AccuracyLevel::Fine => LevelParams {
                h_fine_per_a: 1.0 / 13.5,
                h_fine_per_a_small: 0.25,
                max_step_per_depth: 0.0625,
                grading: 0.2,
                h_max_per_a: 1.5,
                cover_cells: 3000,
                half_width_per_a: 6.0,
                depth_per_a: 6.0,
                n_steps: 128,
                penalty_factor: PENALTY_FACTOR,
                newton_rtol: 1e-7,
                max_newton_its: 30,
                max_cutbacks: 8,
            },
        }
    }
}

impl std::fmt::Display for AccuracyLevel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for AccuracyLevel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "draft" => Ok(AccuracyLevel::Draft),
            "standard" => Ok(AccuracyLevel::Standard),
            "fine" => Ok(AccuracyLevel::Fine),
            other => Err(format!(
                "unknown accuracy level {other:?}: use draft, standard or fine"
            )),
        }
    }
}

/// The knobs of one accuracy level, lengths in units of the expected
/// contact radius `a` at the target force.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct LevelParams {
    /// Element size at the first contact point / a.
    pub h_fine_per_a: f64,
    /// Cap of the element size at the first contact point, in units of
    /// the Tabor contact radius at [`SMALL_FORCE_N`].
    pub h_fine_per_a_small: f64,
    /// Largest depth increment as a fraction of the depth already reached
    /// (the relative increment that sets the return map's error).
    pub max_step_per_depth: f64,
    /// Growth of the element size with the distance ρ from the first
    /// contact point (h = h_fine + grading·ρ).
    pub grading: f64,
    /// Largest element size / a.
    pub h_max_per_a: f64,
    /// Most surface cells over the rigid contact set at the depth a mesh
    /// resolves (`MeshSpec::cover_cells`): the cover is meshed at h_fine
    /// unless that needs more cells, then coarser. The levels refine it by
    /// 1.5 in size (2.25 in cells) like the near field.
    pub cover_cells: usize,
    /// Block half-width / a.
    pub half_width_per_a: f64,
    /// Block depth / a.
    pub depth_per_a: f64,
    /// Planned equal depth increments to the depth limit. The plastic
    /// load path of the backward-Euler return map converges only to first
    /// order in the increment, worst for fast-growing contacts (a vertex
    /// pressed into steel); the step study behind 32/64/128 by level is in
    /// docs/validation/fe-steps.md.
    pub n_steps: usize,
    /// Penalty stiffness in units of E/h, h the local element size at each
    /// contact point ([`PENALTY_FACTOR`]).
    pub penalty_factor: f64,
    /// Relative residual tolerance of Newton.
    pub newton_rtol: f64,
    /// Newton iterations before a step is cut.
    pub max_newton_its: usize,
    /// Step halvings allowed per step.
    pub max_cutbacks: usize,
}

/// What is known about the indenter's shape for the contact-radius estimate.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub enum ShapeHint {
    /// A particle of unknown local curvature (plastic estimate only; an
    /// elastic block is treated as a sphere of radius 1 mm).
    Unknown,
    /// A sphere of this radius, m.
    Sphere {
        /// Radius, m.
        radius_m: f64,
    },
}

/// Smallest force the curves are resolved for, N: a loaded particle of the
/// tribometer carries tens of N, and the dynamics integrates the curve
/// from contact onset.
pub const SMALL_FORCE_N: f64 = 1.0;

/// Radius (m) of the sphere assumed when an elastic contact must be sized
/// and the particle's shape gives no radius.
pub const DEFAULT_SPHERE_RADIUS_M: f64 = 1e-3;

/// Tabor contact radius (m) at `force_n` (eq. `tabor_area_eq`),
/// `√(F/(3σ_flow π))`, or Hertz's radius for a sphere of
/// [`DEFAULT_SPHERE_RADIUS_M`] for the elastic law.
pub fn tabor_contact_radius_m(material: &Material, force_n: f64) -> f64 {
    let sigma = tabor_flow_stress_pa(material);
    if !sigma.is_finite() {
        return crate::fe::sphere::hertz_contact_radius_at_force_m(
            material.e_pa(),
            material.nu(),
            DEFAULT_SPHERE_RADIUS_M,
            force_n,
        );
    }
    (force_n.max(0.0) / (3.0 * sigma) / std::f64::consts::PI).sqrt()
}

/// Representative plastic strain of Tabor's hardness relation (≈ 8 %): the
/// flow stress of a hardening block is taken at this strain.
pub const TABOR_REPRESENTATIVE_STRAIN: f64 = 0.08;

/// Flow stress (Pa) of `material` at Tabor's representative strain
/// (infinite for the elastic law).
pub fn tabor_flow_stress_pa(material: &Material) -> f64 {
    match *material {
        Material::Elastic { .. } => f64::INFINITY,
        Material::PerfectPlastic { sigma0_pa, .. } => sigma0_pa,
        Material::JohnsonCook { a_pa, b_pa, n, .. } => {
            a_pa + b_pa * TABOR_REPRESENTATIVE_STRAIN.powf(n)
        }
    }
}

/// Contact radius (m) expected at `force_n` (eq. `tabor_area_eq`):
/// fully plastic contact with mean pressure 3·σ_flow, `A = F/(3σ_flow)`,
/// `a = √(A/π)`; for the elastic law Hertz's radius for a sphere (radius
/// from `shape`, [`DEFAULT_SPHERE_RADIUS_M`] if unknown). The larger of
/// the two is returned for plastic laws with a sphere hint (elastic
/// contact is wider at small F),
/// capped at the sphere's radius (its equator: no larger contact exists).
pub fn expected_contact_radius_m(material: &Material, force_n: f64, shape: ShapeHint) -> f64 {
    let radius_m = match shape {
        ShapeHint::Sphere { radius_m } => radius_m,
        ShapeHint::Unknown => DEFAULT_SPHERE_RADIUS_M,
    };
    let hertz = crate::fe::sphere::hertz_contact_radius_at_force_m(
        material.e_pa(),
        material.nu(),
        radius_m,
        force_n,
    );
    let sigma = tabor_flow_stress_pa(material);
    if !sigma.is_finite() {
        return hertz;
    }
    let tabor = tabor_contact_radius_m(material, force_n);
    match shape {
        ShapeHint::Sphere { radius_m } => tabor.max(hertz).min(radius_m),
        ShapeHint::Unknown => tabor,
    }
}

/// Mesh and load control of a job at `level` (eq. `level_scaling`):
/// lengths from `expected_contact_radius_m` (see [`LevelParams`]), depth
/// limit `depth_max_m`, force target `force_target_n`; the size at the
/// first contact point is capped by `h_fine_per_a_small` times
/// `material`'s [`tabor_contact_radius_m`] at [`SMALL_FORCE_N`]. The first
/// increment is left at 0 (the deck's default) for the caller to set from
/// the indenter's shape ([`crate::fe::prepare::first_step_m`]).
pub fn mesh_and_control(
    level: AccuracyLevel,
    material: &Material,
    expected_contact_radius_m: f64,
    depth_max_m: f64,
    force_target_n: f64,
) -> (MeshSpec, Control) {
    let p = level.params();
    let a = expected_contact_radius_m;
    let h_fine_m = (p.h_fine_per_a * a)
        .min(p.h_fine_per_a_small * tabor_contact_radius_m(material, SMALL_FORCE_N));
    let mesh = MeshSpec {
        half_width_m: p.half_width_per_a * a,
        depth_m: p.depth_per_a * a,
        h_fine_m,
        grading: p.grading,
        h_max_m: p.h_max_per_a * a,
        cover_cells: p.cover_cells,
    };
    let control = Control {
        force_target_n,
        depth_max_m,
        n_steps: p.n_steps,
        penalty_factor: p.penalty_factor,
        newton_rtol: p.newton_rtol,
        max_newton_its: p.max_newton_its,
        max_cutbacks: p.max_cutbacks,
        kinematics: Default::default(),
        first_step_m: 0.0,
        max_step_per_depth: p.max_step_per_depth,
        mesh_bands: 0,
    };
    (mesh, control)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tabor_radius_gives_three_times_the_flow_stress() {
        let m = Material::copper();
        let a = expected_contact_radius_m(&m, 5000.0, ShapeHint::Unknown);
        let p_mean = 5000.0 / (std::f64::consts::PI * a * a);
        assert!((p_mean / 314e6 - 3.0).abs() < 1e-12, "{p_mean}");
        // steel is harder: smaller contact at the same force
        let s = expected_contact_radius_m(&Material::steel_16mncr5(), 5000.0, ShapeHint::Unknown);
        assert!(s < a);
    }

    #[test]
    fn sphere_contact_radius_is_capped_by_the_sphere_and_h_fine_by_the_small_force() {
        let m = Material::copper();
        // Tabor at 5 kN on copper is 1.30 mm: more than a 1 mm sphere has
        let unknown = expected_contact_radius_m(&m, 5000.0, ShapeHint::Unknown);
        assert!(unknown > 1.2e-3, "{unknown}");
        let a = expected_contact_radius_m(&m, 5000.0, ShapeHint::Sphere { radius_m: 1e-3 });
        assert_eq!(a, 1e-3);
        let a_small = tabor_contact_radius_m(&m, SMALL_FORCE_N);
        assert!(
            (SMALL_FORCE_N / (std::f64::consts::PI * a_small * a_small) / 314e6 - 3.0).abs() < 1e-9
        );
        for l in AccuracyLevel::ALL {
            let (mesh, _) = mesh_and_control(l, &m, a, 2e-4, 5000.0);
            assert!(mesh.h_fine_m <= l.params().h_fine_per_a_small * a_small * (1.0 + 1e-12));
            assert!(mesh.half_width_m >= 6e-3 - 1e-15);
        }
    }

    #[test]
    fn levels_refine_monotonically() {
        let m = Material::copper();
        let mut last: Option<(MeshSpec, Control)> = None;
        for l in AccuracyLevel::ALL {
            let (mesh, c) = mesh_and_control(l, &m, 1e-3, 2e-4, 5000.0);
            assert!(mesh.h_fine_m < mesh.h_max_m);
            assert!(mesh.half_width_m >= 6e-3 - 1e-15);
            if let Some((pm, pc)) = last {
                assert!(mesh.h_fine_m < pm.h_fine_m);
                assert!(mesh.grading < pm.grading);
                assert!(c.n_steps > pc.n_steps);
                assert!(c.newton_rtol < pc.newton_rtol);
                assert!(c.max_step_per_depth < pc.max_step_per_depth);
            }
            last = Some((mesh, c));
        }
        assert_eq!(
            "Standard".parse::<AccuracyLevel>(),
            Ok(AccuracyLevel::Standard)
        );
        assert!("medium".parse::<AccuracyLevel>().is_err());
    }
}
