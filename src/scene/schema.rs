//! The scene schema: one struct per TOML table, every key defaulted to
//! the value of docs/model.md.

use super::{Effect, EffectSet};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Which particle the scene uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ParticleKind {
    /// The built-in example particle (meshes/example-particle.stl).
    #[default]
    Example,
    /// A sphere of radius `radius_m` (an icosphere mesh for the topography).
    Sphere,
    /// A mesh file (STL/OBJ) at `path`.
    Mesh,
}

/// `[particle]`: the particle shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ParticleSpec {
    /// `example`, `sphere` or `mesh`.
    pub kind: ParticleKind,
    /// Mesh file (kind = `mesh`), relative to the working directory.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
    /// Sphere radius, m (kind = `sphere`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<f64>,
    /// `[particle.size]`: grain size distribution (docs/model.md §5.2);
    /// absent: every grain at the particle's own size.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub size: Option<SizeSpec>,
    /// Persistence threshold of the support orientations (docs/model.md
    /// §1.1), as `fe-prepare --persistence`: `"auto"`, `"0.5%"` of max h_p
    /// or a length (`"5um"`); absent: `auto`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub persistence: Option<String>,
    /// Orientation budget, antipodal pairs of critical points, as
    /// `fe-prepare --max-pairs`; absent: 100.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_pairs: Option<usize>,
}

impl Default for ParticleSpec {
    fn default() -> Self {
        ParticleSpec {
            kind: ParticleKind::Example,
            path: None,
            radius_m: None,
            size: None,
            persistence: None,
            max_pairs: None,
        }
    }
}

impl ParticleSpec {
    /// The persistence threshold (`persistence`, default `auto`); the
    /// error names the value and what is allowed.
    pub fn persistence(&self) -> Result<crate::particle::support::Persistence, String> {
        match &self.persistence {
            None => Ok(crate::particle::support::Persistence::DEFAULT),
            Some(s) => crate::particle::support::Persistence::parse(s),
        }
    }

    /// The orientation budget (`max_pairs`, default
    /// [`crate::particle::support::SupportOptions::DEFAULT_MAX_PAIRS`]).
    pub fn max_pairs(&self) -> usize {
        self.max_pairs
            .unwrap_or(crate::particle::support::SupportOptions::DEFAULT_MAX_PAIRS)
    }

    /// The support-orientation search of this particle: default options
    /// with its persistence threshold and orientation budget (an invalid
    /// threshold, refused by [`super::Scene::validate`], falls back to the
    /// default).
    pub fn support_options(&self) -> crate::particle::support::SupportOptions {
        crate::particle::support::SupportOptions {
            persistence: self
                .persistence()
                .unwrap_or(crate::particle::support::Persistence::DEFAULT),
            max_pairs: self.max_pairs(),
            ..Default::default()
        }
    }

    /// Whether the scene sets the simplification (`persistence` or
    /// `max_pairs`) explicitly.
    pub fn sets_simplification(&self) -> bool {
        self.persistence.is_some() || self.max_pairs.is_some()
    }
}

/// Which size distribution `[particle.size]` (or `[particles.size]`) uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SizeDistributionKind {
    /// Every grain at the particle's own size.
    #[default]
    Single,
    /// Log-normal: `d50_m`, `sigma` (of ln d).
    Lognormal,
    /// Cumulative table (sieve analysis): `sizes_m`, `cumulative`.
    Table,
    /// A named FEPA F-grit: `grit` (e.g. "F400"), optional `sigma`.
    Grit,
}

/// `[particle.size]`: grain size distribution by number, sizes as
/// equivalent-volume diameters (docs/model.md §5.2). A grain of size d is
/// the particle scaled by d / d_ref, d_ref the particle's own
/// equivalent-volume diameter; one curve library serves every size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SizeSpec {
    /// `single`, `lognormal`, `table` or `grit`.
    pub distribution: SizeDistributionKind,
    /// Median size d50, m (`lognormal`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d50_m: Option<f64>,
    /// Standard deviation of ln d (`lognormal`; `grit`, default
    /// [`crate::particle::size::DEFAULT_GRIT_SIGMA`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// Sizes of the table, m, increasing (`table`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sizes_m: Option<Vec<f64>>,
    /// Fraction of grains smaller than each size, 0 … 1 (`table`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cumulative: Option<Vec<f64>>,
    /// FEPA F-grit name, e.g. `F400` (`grit`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grit: Option<String>,
}

impl SizeSpec {
    /// The distribution, checked; `prefix` is the scene table for error
    /// keys (`particle.size`, `particles[1].size`).
    pub fn distribution(
        &self,
        prefix: &str,
    ) -> Result<crate::particle::size::SizeDistribution, crate::particle::size::SizeError> {
        use crate::particle::size::{SizeDistribution, SizeError, DEFAULT_GRIT_SIGMA};
        let need = |key: &str, what: &str| SizeError::Invalid {
            key: format!("{prefix}.{key}"),
            reason: format!(
                "distribution = \"{}\" needs {key} ({what})",
                self.kind_name()
            ),
        };
        let unused = |key: &str| SizeError::Invalid {
            key: format!("{prefix}.{key}"),
            reason: format!(
                "not used with distribution = \"{}\"; remove it",
                self.kind_name()
            ),
        };
        let present = [
            ("d50_m", self.d50_m.is_some()),
            ("sigma", self.sigma.is_some()),
            ("sizes_m", self.sizes_m.is_some()),
            ("cumulative", self.cumulative.is_some()),
            ("grit", self.grit.is_some()),
        ];
        let allowed: &[&str] = match self.distribution {
            SizeDistributionKind::Single => &[],
            SizeDistributionKind::Lognormal => &["d50_m", "sigma"],
            SizeDistributionKind::Table => &["sizes_m", "cumulative"],
            SizeDistributionKind::Grit => &["grit", "sigma"],
        };
        if let Some((k, _)) = present.iter().find(|(k, p)| *p && !allowed.contains(k)) {
            return Err(unused(k));
        }
        let d = match self.distribution {
            SizeDistributionKind::Single => SizeDistribution::Single,
            SizeDistributionKind::Lognormal => SizeDistribution::LogNormal {
                d50_m: self.d50_m.ok_or_else(|| need("d50_m", "median size, m"))?,
                sigma: self
                    .sigma
                    .ok_or_else(|| need("sigma", "standard deviation of ln d"))?,
            },
            SizeDistributionKind::Table => SizeDistribution::Table {
                sizes_m: self
                    .sizes_m
                    .clone()
                    .ok_or_else(|| need("sizes_m", "sizes, m"))?,
                cumulative: self
                    .cumulative
                    .clone()
                    .ok_or_else(|| need("cumulative", "cumulative fractions 0 … 1"))?,
            },
            SizeDistributionKind::Grit => SizeDistribution::grit(
                self.grit
                    .as_deref()
                    .ok_or_else(|| need("grit", "a FEPA F-grit name such as \"F400\""))?,
                self.sigma.unwrap_or(DEFAULT_GRIT_SIGMA),
                &format!("{prefix}.grit"),
            )?,
        };
        d.validate(prefix)?;
        Ok(d)
    }

    fn kind_name(&self) -> &'static str {
        match self.distribution {
            SizeDistributionKind::Single => "single",
            SizeDistributionKind::Lognormal => "lognormal",
            SizeDistributionKind::Table => "table",
            SizeDistributionKind::Grit => "grit",
        }
    }
}

/// `[[particles]]`: one particle kind of a mixture (docs/model.md §5.3):
/// its shape (as `[particle]`), library, size distribution and number
/// fraction. A scene has either `[particle]` or `[[particles]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct KindSpec {
    /// Name in outputs (letters, digits, '-', '_'); default `kind<i>`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// `example`, `sphere` or `mesh`.
    pub kind: ParticleKind,
    /// Mesh file (kind = `mesh`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
    /// Sphere radius, m (kind = `sphere`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<f64>,
    /// Number fraction (the kinds' fractions sum to 1).
    pub fraction: f64,
    /// This kind's curve library, as `[curves] library`; absent: that of
    /// `[curves]` (or its default for this particle).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub library: Option<String>,
    /// Size distribution of this kind.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub size: Option<SizeSpec>,
    /// Persistence threshold of this kind's support orientations, as
    /// `[particle] persistence`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub persistence: Option<String>,
    /// Orientation budget of this kind, as `[particle] max_pairs`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_pairs: Option<usize>,
}

impl KindSpec {
    /// The kind's name: `name`, or `kind<i>`.
    pub fn name_or(&self, i: usize) -> String {
        self.name.clone().unwrap_or_else(|| format!("kind{i}"))
    }

    /// The kind's shape as a `[particle]` table.
    pub fn particle_spec(&self) -> ParticleSpec {
        ParticleSpec {
            kind: self.kind,
            path: self.path.clone(),
            radius_m: self.radius_m,
            size: self.size.clone(),
            persistence: self.persistence.clone(),
            max_pairs: self.max_pairs,
        }
    }
}

/// `[materials.disc]`: body 1, copper (docs/model.md §1.2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DiscMaterial {
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Young's modulus, Pa.
    pub youngs_modulus_pa: f64,
    /// Poisson's ratio.
    pub poisson: f64,
    /// Yield stress of the perfectly plastic law, Pa.
    pub yield_stress_pa: f64,
}

impl Default for DiscMaterial {
    fn default() -> Self {
        DiscMaterial {
            density_kg_m3: 8970.0,
            youngs_modulus_pa: 110e9,
            poisson: 0.3,
            yield_stress_pa: 314e6,
        }
    }
}

/// `[materials.specimen]`: body 2, case-hardened 16MnCr5 with Johnson–Cook
/// hardening σ_y = A + B·ε_p^n (docs/model.md §1.2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpecimenMaterial {
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Young's modulus, Pa.
    pub youngs_modulus_pa: f64,
    /// Poisson's ratio.
    pub poisson: f64,
    /// Johnson–Cook A (initial yield stress), Pa.
    pub jc_a_pa: f64,
    /// Johnson–Cook B, Pa.
    pub jc_b_pa: f64,
    /// Johnson–Cook n.
    pub jc_n: f64,
}

impl Default for SpecimenMaterial {
    fn default() -> Self {
        SpecimenMaterial {
            density_kg_m3: 7760.0,
            youngs_modulus_pa: 210e9,
            poisson: 0.3,
            jc_a_pa: 588e6,
            jc_b_pa: 680e6,
            jc_n: 0.4,
        }
    }
}

/// `[materials]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct MaterialsSpec {
    /// Body 1 (disc, copper).
    pub disc: DiscMaterial,
    /// Body 2 (specimen, 16MnCr5).
    pub specimen: SpecimenMaterial,
}

impl MaterialsSpec {
    /// The FE material laws implied by the effects: `plasticity` off ⇒ both
    /// elastic; `hardening` off ⇒ steel perfectly plastic at σ0 = A.
    /// Returns (disc, specimen).
    pub fn fe_materials(
        &self,
        effects: &EffectSet,
    ) -> (crate::fe::job::Material, crate::fe::job::Material) {
        use crate::fe::job::Material;
        let d = &self.disc;
        let s = &self.specimen;
        if !effects.contains(Effect::Plasticity) {
            return (
                Material::Elastic {
                    e_pa: d.youngs_modulus_pa,
                    nu: d.poisson,
                },
                Material::Elastic {
                    e_pa: s.youngs_modulus_pa,
                    nu: s.poisson,
                },
            );
        }
        let disc = Material::PerfectPlastic {
            e_pa: d.youngs_modulus_pa,
            nu: d.poisson,
            sigma0_pa: d.yield_stress_pa,
        };
        let spec = if effects.contains(Effect::Hardening) {
            Material::JohnsonCook {
                e_pa: s.youngs_modulus_pa,
                nu: s.poisson,
                a_pa: s.jc_a_pa,
                b_pa: s.jc_b_pa,
                n: s.jc_n,
            }
        } else {
            Material::PerfectPlastic {
                e_pa: s.youngs_modulus_pa,
                nu: s.poisson,
                sigma0_pa: s.jc_a_pa,
            }
        };
        (disc, spec)
    }
}

/// FE solver backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FeBackend {
    /// FreeFEM 4.x: the same curves as dolfinx on the same mesh, at about
    /// three times the CPU time.
    Freefem,
    /// FEniCSx (dolfinx), the default: equal results on every compared
    /// job at about a third of FreeFEM's CPU time (docs/validation.md).
    #[default]
    Dolfinx,
}

impl FeBackend {
    /// The name used on the command line (`--backend`).
    pub fn name(self) -> &'static str {
        match self {
            FeBackend::Freefem => "freefem",
            FeBackend::Dolfinx => "dolfinx",
        }
    }
}

/// `[fe]`: how the curve library is (or would be) computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeSpec {
    /// `freefem` or `dolfinx`.
    pub backend: FeBackend,
    /// Accuracy level: `draft`, `standard` or `fine`.
    pub level: String,
    /// Extra antipodal pairs of support orientations beyond the critical
    /// points of h_p (accuracy knob of the interpolation, docs/model.md §1.1).
    pub extra_pairs: usize,
    /// `small` (default) or `finite` strain (finite needs `backend = "dolfinx"`).
    #[serde(skip_serializing_if = "crate::fe::job::Kinematics::is_small")]
    pub kinematics: crate::fe::job::Kinematics,
}

impl FeSpec {
    /// The solver part of FE folder names: the backend's name, with
    /// `-finite` for finite strain (small-strain folders are unchanged).
    pub fn folder_solver(&self) -> String {
        match self.kinematics {
            crate::fe::job::Kinematics::Small => self.backend.name().to_string(),
            crate::fe::job::Kinematics::Finite => format!("{}-finite", self.backend.name()),
        }
    }
}

/// Accuracy levels the FE pipeline knows.
pub const FE_LEVELS: [&str; 3] = ["draft", "standard", "fine"];

impl Default for FeSpec {
    fn default() -> Self {
        FeSpec {
            backend: FeBackend::Dolfinx,
            level: "draft".into(),
            extra_pairs: 0,
            kinematics: crate::fe::job::Kinematics::Small,
        }
    }
}

/// `[curves]`: which curve library the dynamics reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct CurvesSpec {
    /// `"analytic"` (analytic contact model of `curves::analytic`, labelled
    /// as such in every output), `"fe"` (the FE cache for this particle,
    /// materials, backend, level and extra pairs), or a path to a
    /// library JSON. Absent: the shipped
    /// [`DEFAULT_LIBRARY`] for the example particle with default materials
    /// and no extra pairs, otherwise `"fe"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub library: Option<String>,
    /// How h*(F) is interpolated over orientation: `"paper"` (docs/model.md §1.4,
    /// `h* = Σ g_i·h_i`) or `"exact_height"` (§5.1, the exact hull height
    /// h_p(r) minus the interpolated approach). Absent: see
    /// [`Scene::interpolation_mode`](super::Scene::interpolation_mode).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interpolation: Option<crate::curves::eval::InterpolationMode>,
}

/// The shipped FE library of the example particle.
pub const DEFAULT_LIBRARY: &str = "results/example-particle/library.json";

/// `[tribometer]`: geometry of docs/model.md §2.1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TribometerSpec {
    /// Disc rotation axis (x_c, y_c), m.
    pub disc_centre_m: [f64; 2],
    /// Radius at which v_T is prescribed (distance axis → specimen centre), m.
    pub disc_reference_radius_m: f64,
    /// Specimen length along the sliding direction y, m.
    pub specimen_length_y_m: f64,
    /// Specimen width across (x), m.
    pub specimen_width_x_m: f64,
    /// Chamfer angle, degrees.
    pub chamfer_angle_deg: f64,
    /// Chamfer width along y, m.
    pub chamfer_width_m: f64,
    /// Particle sector inner radius, m.
    pub sector_r_min_m: f64,
    /// Particle sector outer radius, m.
    pub sector_r_max_m: f64,
    /// Particle sector start angle (about the disc axis, from +x), rad.
    pub sector_theta_min_rad: f64,
    /// Particle sector end angle, rad.
    pub sector_theta_max_rad: f64,
    /// Initial gap h0(0), m.
    pub h0_initial_m: f64,
    /// Gravitational acceleration, m/s².
    pub gravity_m_per_s2: f64,
}

impl Default for TribometerSpec {
    fn default() -> Self {
        TribometerSpec {
            disc_centre_m: [-0.1, 0.0],
            disc_reference_radius_m: 0.1,
            specimen_length_y_m: 0.020,
            specimen_width_x_m: 0.030,
            chamfer_angle_deg: 30.0,
            chamfer_width_m: 1.2e-3,
            sector_r_min_m: 0.085,
            sector_r_max_m: 0.1154,
            sector_theta_min_rad: -0.177,
            sector_theta_max_rad: 0.118,
            h0_initial_m: 3.9e-3,
            gravity_m_per_s2: 9.81,
        }
    }
}

/// `[operating]`: the operating point (docs/model.md §2.5 factors) and run length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OperatingSpec {
    /// Number of particles n_p.
    pub n_particles: usize,
    /// Tangential disc velocity under the specimen centre v_T, m/s.
    pub v_t_m_per_s: f64,
    /// Dead-weight load F_g, N (also sets the mass m2 = F_g/g).
    pub f_g_n: f64,
    /// Disc travel under the specimen centre s, m (simulated time s / v_T).
    pub travel_m: f64,
    /// Travel at the start excluded from statistics and topography, m.
    pub settle_travel_m: f64,
}

impl Default for OperatingSpec {
    fn default() -> Self {
        OperatingSpec {
            n_particles: 30,
            v_t_m_per_s: 0.12,
            f_g_n: 300.0,
            travel_m: 0.5,
            settle_travel_m: 0.0,
        }
    }
}

impl OperatingSpec {
    /// Simulated time T = s / v_T, s.
    pub fn duration_s(&self) -> f64 {
        self.travel_m / self.v_t_m_per_s
    }
}

/// `[integrator]`: time integration accuracy and output sampling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IntegratorSpec {
    /// Relative tolerance of the adaptive step control (the dynamics derives
    /// its absolute tolerances from it and fixed scales).
    pub rtol: f64,
    /// Largest allowed step, s; absent: the dynamics' default (the time the
    /// disc needs to move 0.1 mm at r_max).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_step_s: Option<f64>,
    /// Spacing of the uniformly spaced output times, s (statistics use them).
    pub output_dt_s: f64,
    /// Particle histories (and topography tracks) are recorded at every
    /// `history_stride`-th output time.
    pub history_stride: usize,
    /// Members per statistical sample particle (docs/model.md §5.5): the
    /// particles move in bodies of this many, each body one position and
    /// one rolling state carrying the sum of its members' forces; 1 (the
    /// default) is the exact model. Must lie in 1 … n_particles; the last
    /// body takes the remainder when k does not divide n_particles.
    #[serde(skip_serializing_if = "is_one")]
    pub sample_size: usize,
    /// How contact flips and far re-entries meet the steps: `"in_step"`
    /// (default: a flip is applied inside the step, the cost follows the
    /// particles at the footprint) or `"exact"` (every flip ends a step).
    pub event_steps: crate::dynamics::EventSteps,
    /// The W-method: `"ros2"` (default: two stages, order 2) or
    /// `"ros34pw2"` (four stages, order 3, docs/model.md §2.2).
    #[serde(skip_serializing_if = "is_ros2")]
    pub method: crate::dynamics::Method,
}

fn is_ros2(m: &crate::dynamics::Method) -> bool {
    *m == crate::dynamics::Method::Ros2
}

fn is_one(k: &usize) -> bool {
    *k == 1
}

impl Default for IntegratorSpec {
    /// The dynamics stage's defaults ([`crate::dynamics::SimConfig`]).
    fn default() -> Self {
        let d = crate::dynamics::SimConfig::default();
        IntegratorSpec {
            rtol: d.rtol,
            max_step_s: d.max_step_s,
            output_dt_s: d.output_dt_s,
            history_stride: d.history_stride,
            sample_size: d.sample_size,
            event_steps: d.event_steps,
            method: d.method,
        }
    }
}

/// `[topography]`: grid of the depth map (used only with the `topography`
/// effect; the footprint is the specimen's, chamfers counted as flat).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TopographySpec {
    /// Target grid spacing, m (the same along x and y; adjusted so that a
    /// whole number of cells fits the footprint).
    pub resolution_m: f64,
    /// Largest motion of a hull point between two stamps, as a fraction of
    /// the grid spacing (1: a continuous track at the grid's resolution).
    pub substep_fraction: f64,
}

impl Default for TopographySpec {
    fn default() -> Self {
        TopographySpec {
            resolution_m: 10e-6,
            substep_fraction: 1.0,
        }
    }
}

/// A validated scene with every default filled in.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Name (default: the file stem).
    pub name: String,
    /// Free text.
    pub description: String,
    /// Seed of the random initial and re-entry states.
    pub seed: u64,
    /// The effects to compute.
    pub effects: EffectSet,
    /// `inlet_hold_load`: what a particle held at the inlet edge carries
    /// (used with the `inlet_restraint` effect; docs/model.md §2.3).
    pub inlet_hold_load: crate::dynamics::config::InletHoldLoad,
    /// `[particle]`.
    pub particle: ParticleSpec,
    /// `[[particles]]`: the kinds of a mixture (empty: one kind, `[particle]`).
    pub particles: Vec<KindSpec>,
    /// `[materials]`.
    pub materials: MaterialsSpec,
    /// `[fe]`.
    pub fe: FeSpec,
    /// `[curves]`.
    pub curves: CurvesSpec,
    /// `[tribometer]`.
    pub tribometer: TribometerSpec,
    /// `[operating]`.
    pub operating: OperatingSpec,
    /// `[integrator]`.
    pub integrator: IntegratorSpec,
    /// `[topography]`.
    pub topography: TopographySpec,
    /// `[sanity]`: thresholds of the physical sanity flags of the summary.
    pub sanity: crate::dynamics::config::SanityLimits,
}

pub(super) fn default_seed() -> u64 {
    1
}

impl Default for Scene {
    /// The paper's test 1 with the full model ([`EffectSet::paper`]).
    fn default() -> Self {
        Scene {
            name: "scene".into(),
            description: String::new(),
            seed: default_seed(),
            effects: EffectSet::paper(),
            inlet_hold_load: Default::default(),
            particle: ParticleSpec::default(),
            particles: Vec::new(),
            materials: MaterialsSpec::default(),
            fe: FeSpec::default(),
            curves: CurvesSpec::default(),
            tribometer: TribometerSpec::default(),
            operating: OperatingSpec::default(),
            integrator: IntegratorSpec::default(),
            topography: TopographySpec::default(),
            sanity: Default::default(),
        }
    }
}

impl Scene {
    /// Whether the scene lists several kinds or a size distribution (so
    /// that the outputs carry per-kind columns and summaries).
    pub fn has_kinds_or_sizes(&self) -> bool {
        !self.particles.is_empty()
            || self
                .particle
                .size
                .as_ref()
                .is_some_and(|s| s.distribution != SizeDistributionKind::Single)
    }

    /// The single-kind scene of kind `i` of `[[particles]]`: `[particle]`
    /// is the kind's shape and size, `[curves] library` the kind's if it
    /// names one; everything else as in this scene. The scene itself for
    /// a scene without `[[particles]]` (i = 0).
    pub fn kind_scene(&self, i: usize) -> Scene {
        let mut s = self.clone();
        if let Some(k) = self.particles.get(i) {
            s.particle = k.particle_spec();
            if let Some(lib) = &k.library {
                s.curves.library = Some(lib.clone());
            }
        }
        s.particles.clear();
        s
    }

    /// Number of particle kinds (1 without `[[particles]]`).
    pub fn n_kinds(&self) -> usize {
        self.particles.len().max(1)
    }

    /// Name of kind i (`particle` without `[[particles]]`).
    pub fn kind_name(&self, i: usize) -> String {
        match self.particles.get(i) {
            Some(k) => k.name_or(i),
            None => "particle".into(),
        }
    }
}
