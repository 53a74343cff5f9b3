//! Scene files: one TOML file describes a whole study — particle, materials,
//! FE backend and accuracy, curve library, tribometer geometry, operating
//! point, integrator, seed, topography resolution — and names the optional
//! physics and outputs it wants in `effects = [...]` (SPEC §4: "simulate
//! only the effects a scene calls for").
//!
//! Every key has the SPEC's default, so a scene lists only what differs.
//! Unknown keys and unknown effects are errors that name the key (or
//! effect) with its line and column in the file. `scenes/example.toml`
//! documents every key.
//!
//! Two layers: [`Scene`] is the validated, fully defaulted description
//! (with the effects as an [`EffectSet`]); the raw file layer keeps the
//! source spans of the effect strings so that errors can point at them.
//! [`Scene::to_toml_string`] writes a scene back; parsing that text gives
//! the same [`Scene`].

pub mod analytic;
pub mod design;
pub mod pipeline;
pub mod resolve;
pub mod sphere_fe;

use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::fmt;
use std::path::{Path, PathBuf};

/// Errors reading or validating a scene. Every variant names the file
/// (`origin`) and, where it has one, the line and column (1-based).
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene {path}: {source}")]
    Io {
        /// The scene file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// TOML syntax error, unknown key, or a value of the wrong type.
    #[error("{origin}:{line}:{column}: {message}")]
    Parse {
        /// The scene file (or `<string>`).
        origin: String,
        /// Line, 1-based.
        line: usize,
        /// Column (characters), 1-based.
        column: usize,
        /// What toml reported (for an unknown key: "unknown field `key`, expected …").
        message: String,
    },
    /// An entry of `effects = [...]` that is not a known effect.
    #[error("{origin}:{line}:{column}: unknown effect {name:?}; known effects: {known}")]
    UnknownEffect {
        /// The scene file.
        origin: String,
        /// Line of the offending string, 1-based.
        line: usize,
        /// Column of the offending string (its opening quote), 1-based.
        column: usize,
        /// The offending effect name.
        name: String,
        /// The known effect names, comma separated.
        known: String,
    },
    /// A value that parses but violates a constraint (e.g. a negative load).
    #[error("{origin}: invalid value of `{key}`: {reason}")]
    Invalid {
        /// The scene file.
        origin: String,
        /// Dotted key path, e.g. `operating.f_g_n`.
        key: String,
        /// What is wrong and what would be accepted.
        reason: String,
    },
}

/// Converts a byte offset of `text` into a 1-based (line, column); the
/// column counts characters, not bytes.
pub fn line_col(text: &str, byte_offset: usize) -> (usize, usize) {
    let off = byte_offset.min(text.len());
    let before = &text[..text.floor_char_boundary_compat(off)];
    let line = before.matches('\n').count() + 1;
    let col = match before.rfind('\n') {
        Some(i) => before[i + 1..].chars().count() + 1,
        None => before.chars().count() + 1,
    };
    (line, col)
}

/// `str::floor_char_boundary` is unstable; this is the same for our use.
trait FloorCharBoundary {
    fn floor_char_boundary_compat(&self, i: usize) -> usize;
}

impl FloorCharBoundary for str {
    fn floor_char_boundary_compat(&self, mut i: usize) -> usize {
        while i > 0 && !self.is_char_boundary(i) {
            i -= 1;
        }
        i
    }
}

/// The optional physics and outputs a scene can ask for. Only the listed
/// effects are computed (SPEC §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Effect {
    /// FE material laws with plasticity (copper perfectly plastic, steel
    /// plastic). Without it both bodies are linear elastic.
    Plasticity,
    /// Johnson–Cook hardening of the steel (needs `plasticity`); without it
    /// the steel is perfectly plastic at σ_y = A.
    Hardening,
    /// Eq. 2 loading/unloading weight q; without it F = F_load (q = 1).
    LoadUnload,
    /// Rolling of particles between the bodies (λ = 0.5 and the rolling
    /// rotation ω_x, ω_y); without it every particle is carried by the disc.
    Rolling,
    /// The 30° inlet/outlet chamfers of the specimen; without them the gap
    /// is z2 over the whole footprint.
    Chamfers,
    /// Inlet restraint: particles taller than the inlet gap wait at the edge.
    InletRestraint,
    /// Re-entry redraw: a particle leaving the sector gets a new radius,
    /// orientation and alignment (SPEC §2.3); without it it keeps radius and
    /// orientation and is only rotated back.
    ReentryRedraw,
    /// Initial redraw: particles that do not fit under the specimen at t = 0
    /// are redrawn until they fit (SPEC §2.3 default).
    InitialRedraw,
    /// Keep and write every particle's history (force, position,
    /// orientation, λ) — needed by `topography`.
    ParticleHistories,
    /// Topography model (SPEC §3): depth map, maximum depth, processed area.
    /// Implies that particle tracks are recorded.
    Topography,
    /// PNG plots of the time series and of the depth map.
    Plots,
}

impl Effect {
    /// Every effect, in the canonical order.
    pub const ALL: [Effect; 11] = [
        Effect::Plasticity,
        Effect::Hardening,
        Effect::LoadUnload,
        Effect::Rolling,
        Effect::Chamfers,
        Effect::InletRestraint,
        Effect::ReentryRedraw,
        Effect::InitialRedraw,
        Effect::ParticleHistories,
        Effect::Topography,
        Effect::Plots,
    ];

    /// The name used in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Effect::Plasticity => "plasticity",
            Effect::Hardening => "hardening",
            Effect::LoadUnload => "load_unload",
            Effect::Rolling => "rolling",
            Effect::Chamfers => "chamfers",
            Effect::InletRestraint => "inlet_restraint",
            Effect::ReentryRedraw => "reentry_redraw",
            Effect::InitialRedraw => "initial_redraw",
            Effect::ParticleHistories => "particle_histories",
            Effect::Topography => "topography",
            Effect::Plots => "plots",
        }
    }

    /// Parses a scene-file name.
    pub fn from_name(name: &str) -> Option<Effect> {
        Effect::ALL.into_iter().find(|e| e.name() == name)
    }

    /// The known names, comma separated (for error messages).
    pub fn known_names() -> String {
        Effect::ALL.map(|e| e.name()).join(", ")
    }
}

impl fmt::Display for Effect {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A set of effects.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EffectSet(BTreeSet<Effect>);

impl EffectSet {
    /// The empty set.
    pub fn none() -> Self {
        EffectSet(BTreeSet::new())
    }

    /// The full model of the paper: every physics effect, the initial
    /// redraw, topography and plots (not the per-particle history files).
    pub fn paper() -> Self {
        Effect::ALL
            .into_iter()
            .filter(|e| *e != Effect::ParticleHistories)
            .collect()
    }

    /// Whether `e` is in the set.
    pub fn contains(&self, e: Effect) -> bool {
        self.0.contains(&e)
    }

    /// Adds `e`.
    pub fn insert(&mut self, e: Effect) {
        self.0.insert(e);
    }

    /// Removes `e`.
    pub fn remove(&mut self, e: Effect) {
        self.0.remove(&e);
    }

    /// The effects in canonical order.
    pub fn iter(&self) -> impl Iterator<Item = Effect> + '_ {
        self.0.iter().copied()
    }

    /// The names, in canonical order.
    pub fn names(&self) -> Vec<String> {
        self.iter().map(|e| e.name().to_owned()).collect()
    }
}

impl FromIterator<Effect> for EffectSet {
    fn from_iter<I: IntoIterator<Item = Effect>>(iter: I) -> Self {
        EffectSet(iter.into_iter().collect())
    }
}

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
}

impl Default for ParticleSpec {
    fn default() -> Self {
        ParticleSpec {
            kind: ParticleKind::Example,
            path: None,
            radius_m: None,
        }
    }
}

/// `[materials.disc]`: body 1, copper (SPEC §1.2).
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
/// hardening σ_y = A + B·ε_p^n (SPEC §1.2).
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
    /// FreeFEM 4.x, the default (the robust one on the hard cases).
    #[default]
    Freefem,
    /// FEniCSx (dolfinx): the same curves on the same mesh at about a
    /// third of the CPU time.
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
    /// points of h_p (accuracy knob of the interpolation, SPEC §1.1).
    pub extra_pairs: usize,
}

/// Accuracy levels the FE pipeline knows.
pub const FE_LEVELS: [&str; 3] = ["draft", "standard", "fine"];

impl Default for FeSpec {
    fn default() -> Self {
        FeSpec {
            backend: FeBackend::Freefem,
            level: "draft".into(),
            extra_pairs: 0,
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
}

/// The shipped FE library of the example particle.
pub const DEFAULT_LIBRARY: &str = "results/example-particle/library.json";

/// `[tribometer]`: geometry of SPEC §2.1.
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

/// `[operating]`: the operating point (SPEC §2.5 factors) and run length.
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
    /// `[particle]`.
    pub particle: ParticleSpec,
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
}

/// The raw file layer: as [`Scene`] but effects with their source spans.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(default)]
    description: String,
    #[serde(default = "default_seed")]
    seed: u64,
    effects: Vec<toml::Spanned<String>>,
    #[serde(default)]
    particle: ParticleSpec,
    #[serde(default)]
    materials: MaterialsSpec,
    #[serde(default)]
    fe: FeSpec,
    #[serde(default)]
    curves: CurvesSpec,
    #[serde(default)]
    tribometer: TribometerSpec,
    #[serde(default)]
    operating: OperatingSpec,
    #[serde(default)]
    integrator: IntegratorSpec,
    #[serde(default)]
    topography: TopographySpec,
}

fn default_seed() -> u64 {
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
            particle: ParticleSpec::default(),
            materials: MaterialsSpec::default(),
            fe: FeSpec::default(),
            curves: CurvesSpec::default(),
            tribometer: TribometerSpec::default(),
            operating: OperatingSpec::default(),
            integrator: IntegratorSpec::default(),
            topography: TopographySpec::default(),
        }
    }
}

impl Scene {
    /// Reads and validates a scene file; the name defaults to the file stem.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_owned(),
            source,
        })?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene".into());
        Scene::parse(&text, &path.display().to_string(), &stem)
    }

    /// Parses and validates scene text. `origin` names the text in errors;
    /// `default_name` is used when the scene has no `name`.
    pub fn parse(text: &str, origin: &str, default_name: &str) -> Result<Scene, SceneError> {
        let raw: SceneFile = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map_or((1, 1), |s| line_col(text, s.start));
            SceneError::Parse {
                origin: origin.to_owned(),
                line,
                column,
                message: e.message().trim().to_owned(),
            }
        })?;
        let mut effects = EffectSet::none();
        for s in &raw.effects {
            match Effect::from_name(s.get_ref()) {
                Some(e) => effects.insert(e),
                None => {
                    let (line, column) = line_col(text, s.span().start);
                    return Err(SceneError::UnknownEffect {
                        origin: origin.to_owned(),
                        line,
                        column,
                        name: s.get_ref().clone(),
                        known: Effect::known_names(),
                    });
                }
            }
        }
        let scene = Scene {
            name: raw.name.unwrap_or_else(|| default_name.to_owned()),
            description: raw.description,
            seed: raw.seed,
            effects,
            particle: raw.particle,
            materials: raw.materials,
            fe: raw.fe,
            curves: raw.curves,
            tribometer: raw.tribometer,
            operating: raw.operating,
            integrator: raw.integrator,
            topography: raw.topography,
        };
        scene.validate(origin)?;
        Ok(scene)
    }

    /// Checks the constraints that serde cannot express.
    pub fn validate(&self, origin: &str) -> Result<(), SceneError> {
        let bad = |key: &str, reason: String| SceneError::Invalid {
            origin: origin.to_owned(),
            key: key.to_owned(),
            reason,
        };
        let positive = |key: &str, v: f64| -> Result<(), SceneError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(key, format!("{v} must be finite and > 0")))
            }
        };
        match self.particle.kind {
            ParticleKind::Sphere => match self.particle.radius_m {
                Some(r) => positive("particle.radius_m", r)?,
                None => {
                    return Err(bad(
                        "particle.radius_m",
                        "kind = \"sphere\" needs radius_m (m), e.g. radius_m = 1.5e-3".into(),
                    ))
                }
            },
            ParticleKind::Mesh => {
                if self.particle.path.is_none() {
                    return Err(bad(
                        "particle.path",
                        "kind = \"mesh\" needs path = \"file.stl\" (STL or OBJ)".into(),
                    ));
                }
            }
            ParticleKind::Example => {}
        }
        if self.particle.kind != ParticleKind::Sphere && self.particle.radius_m.is_some() {
            return Err(bad(
                "particle.radius_m",
                "only used with kind = \"sphere\"; remove it".into(),
            ));
        }
        if self.particle.kind != ParticleKind::Mesh && self.particle.path.is_some() {
            return Err(bad(
                "particle.path",
                "only used with kind = \"mesh\"; remove it or set kind = \"mesh\"".into(),
            ));
        }
        if self.effects.contains(Effect::Hardening) && !self.effects.contains(Effect::Plasticity) {
            return Err(bad(
                "effects",
                "\"hardening\" needs \"plasticity\" (hardening is a plastic law)".into(),
            ));
        }
        if !FE_LEVELS.contains(&self.fe.level.as_str()) {
            return Err(bad(
                "fe.level",
                format!(
                    "{:?}; expected one of {}",
                    self.fe.level,
                    FE_LEVELS.join(", ")
                ),
            ));
        }
        let m = &self.materials;
        for (k, v) in [
            ("materials.disc.density_kg_m3", m.disc.density_kg_m3),
            ("materials.disc.youngs_modulus_pa", m.disc.youngs_modulus_pa),
            ("materials.disc.yield_stress_pa", m.disc.yield_stress_pa),
            ("materials.specimen.density_kg_m3", m.specimen.density_kg_m3),
            (
                "materials.specimen.youngs_modulus_pa",
                m.specimen.youngs_modulus_pa,
            ),
            ("materials.specimen.jc_a_pa", m.specimen.jc_a_pa),
            ("materials.specimen.jc_n", m.specimen.jc_n),
        ] {
            positive(k, v)?;
        }
        for (k, v) in [
            ("materials.disc.poisson", m.disc.poisson),
            ("materials.specimen.poisson", m.specimen.poisson),
        ] {
            if !(0.0..0.5).contains(&v) {
                return Err(bad(k, format!("{v} must lie in [0, 0.5)")));
            }
        }
        if m.specimen.jc_b_pa.is_nan() || m.specimen.jc_b_pa < 0.0 {
            return Err(bad(
                "materials.specimen.jc_b_pa",
                format!("{} must be ≥ 0", m.specimen.jc_b_pa),
            ));
        }
        let t = &self.tribometer;
        for (k, v) in [
            (
                "tribometer.disc_reference_radius_m",
                t.disc_reference_radius_m,
            ),
            ("tribometer.specimen_length_y_m", t.specimen_length_y_m),
            ("tribometer.specimen_width_x_m", t.specimen_width_x_m),
            ("tribometer.chamfer_width_m", t.chamfer_width_m),
            ("tribometer.sector_r_min_m", t.sector_r_min_m),
            ("tribometer.h0_initial_m", t.h0_initial_m),
            ("tribometer.gravity_m_per_s2", t.gravity_m_per_s2),
        ] {
            positive(k, v)?;
        }
        if !(t.chamfer_angle_deg > 0.0 && t.chamfer_angle_deg < 90.0) {
            return Err(bad(
                "tribometer.chamfer_angle_deg",
                format!("{} must lie in (0, 90)", t.chamfer_angle_deg),
            ));
        }
        if 2.0 * t.chamfer_width_m >= t.specimen_length_y_m {
            return Err(bad(
                "tribometer.chamfer_width_m",
                "two chamfers must be shorter than the specimen length".into(),
            ));
        }
        if t.sector_r_max_m.partial_cmp(&t.sector_r_min_m) != Some(std::cmp::Ordering::Greater) {
            return Err(bad(
                "tribometer.sector_r_max_m",
                "must be larger than sector_r_min_m".into(),
            ));
        }
        if t.sector_theta_max_rad.partial_cmp(&t.sector_theta_min_rad)
            != Some(std::cmp::Ordering::Greater)
        {
            return Err(bad(
                "tribometer.sector_theta_max_rad",
                "must be larger than sector_theta_min_rad".into(),
            ));
        }
        let o = &self.operating;
        if o.n_particles == 0 {
            return Err(bad("operating.n_particles", "must be ≥ 1".into()));
        }
        positive("operating.v_t_m_per_s", o.v_t_m_per_s)?;
        positive("operating.f_g_n", o.f_g_n)?;
        positive("operating.travel_m", o.travel_m)?;
        if !(o.settle_travel_m >= 0.0 && o.settle_travel_m < o.travel_m) {
            return Err(bad(
                "operating.settle_travel_m",
                format!("{} must lie in [0, travel_m)", o.settle_travel_m),
            ));
        }
        let i = &self.integrator;
        if !(i.rtol > 0.0 && i.rtol < 1.0) {
            return Err(bad(
                "integrator.rtol",
                format!("{} must lie in (0, 1)", i.rtol),
            ));
        }
        if let Some(h) = i.max_step_s {
            positive("integrator.max_step_s", h)?;
        }
        if i.history_stride == 0 {
            return Err(bad("integrator.history_stride", "must be ≥ 1".into()));
        }
        positive("integrator.output_dt_s", i.output_dt_s)?;
        positive("topography.resolution_m", self.topography.resolution_m)?;
        positive(
            "topography.substep_fraction",
            self.topography.substep_fraction,
        )?;
        if let Some(lib) = &self.curves.library {
            if lib.trim().is_empty() {
                return Err(bad(
                    "curves.library",
                    "empty; use \"analytic\", \"fe\" or a path (or omit the key)".into(),
                ));
            }
        }
        Ok(())
    }

    /// Writes the scene as TOML (every key, defaults included); parsing
    /// the result gives an equal scene.
    pub fn to_toml_string(&self) -> String {
        let raw = SceneFile {
            name: Some(self.name.clone()),
            description: self.description.clone(),
            seed: self.seed,
            effects: self
                .effects
                .names()
                .into_iter()
                .map(|n| toml::Spanned::new(0..0, n))
                .collect(),
            particle: self.particle.clone(),
            materials: self.materials,
            fe: self.fe.clone(),
            curves: self.curves.clone(),
            tribometer: self.tribometer.clone(),
            operating: self.operating.clone(),
            integrator: self.integrator.clone(),
            topography: self.topography.clone(),
        };
        // Serialising plain structs of numbers, strings and arrays cannot fail.
        toml::to_string_pretty(&raw).unwrap_or_else(|e| format!("# serialisation failed: {e}\n"))
    }

    /// The dynamics parameters of this scene (SPEC §2). The effects map
    /// one to one onto [`crate::dynamics::Effects`]; `topography` also
    /// switches on the per-particle histories, because the tracks come from
    /// them.
    #[allow(clippy::needless_update)]
    pub fn sim_config(&self) -> crate::dynamics::SimConfig {
        let e = &self.effects;
        let t = &self.tribometer;
        let o = &self.operating;
        let i = &self.integrator;
        crate::dynamics::SimConfig {
            n_particles: o.n_particles,
            v_t_m_per_s: o.v_t_m_per_s,
            f_g_n: o.f_g_n,
            travel_m: o.travel_m,
            seed: self.seed,
            rtol: i.rtol,
            h0_initial_m: t.h0_initial_m,
            h0dot_initial_m_per_s: 0.0,
            gravity_m_per_s2: t.gravity_m_per_s2,
            disc_centre_m: t.disc_centre_m,
            disc_reference_radius_m: t.disc_reference_radius_m,
            specimen_length_y_m: t.specimen_length_y_m,
            specimen_width_x_m: t.specimen_width_x_m,
            chamfer_width_m: t.chamfer_width_m,
            chamfer_angle_deg: t.chamfer_angle_deg,
            sector_r_min_m: t.sector_r_min_m,
            sector_r_max_m: t.sector_r_max_m,
            sector_theta_min_rad: t.sector_theta_min_rad,
            sector_theta_max_rad: t.sector_theta_max_rad,
            output_dt_s: i.output_dt_s,
            history_stride: i.history_stride,
            settle_travel_m: o.settle_travel_m,
            max_step_s: i.max_step_s,
            effects: crate::dynamics::Effects {
                load_unload_weighting: e.contains(Effect::LoadUnload),
                rolling: e.contains(Effect::Rolling),
                chamfers: e.contains(Effect::Chamfers),
                inlet_restraint: e.contains(Effect::InletRestraint),
                reentry_redraw: e.contains(Effect::ReentryRedraw),
                initial_overlap_redraw: e.contains(Effect::InitialRedraw),
                particle_histories: e.contains(Effect::ParticleHistories)
                    || e.contains(Effect::Topography),
            },
            // Fields the scene does not set (the dynamics stage may add
            // some) keep the dynamics defaults.
            ..Default::default()
        }
    }

    /// The topography grid of this scene (footprint = the specimen's).
    pub fn topography_config(&self) -> crate::topography::TopographyConfig {
        crate::topography::TopographyConfig {
            resolution_m: self.topography.resolution_m,
            footprint_x_m: self.tribometer.specimen_width_x_m,
            footprint_y_m: self.tribometer.specimen_length_y_m,
            substep_fraction: self.topography.substep_fraction,
            ..Default::default()
        }
    }

    /// A JSON value of the whole scene (for summaries and reports).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "effects": self.effects.names(),
            "particle": self.particle,
            "materials": self.materials,
            "fe": self.fe,
            "curves": self.curves,
            "tribometer": self.tribometer,
            "operating": self.operating,
            "integrator": self.integrator,
            "topography": self.topography,
        })
    }

    /// The paper's test `k` (1…13) of SPEC §2.5 with the full model and
    /// the default geometry: n_p, v_T, F_g from the table, s = 0.5 m.
    pub fn paper_test(k: usize) -> Option<Scene> {
        let (n_p, v_t, f_g) = *PAPER_TESTS.get(k.checked_sub(1)?)?;
        let mut s = Scene {
            name: format!("paper-test-{k:02}"),
            description: format!(
                "SPEC §2.5 test {k}: n_p = {n_p}, v_T = {v_t} m/s, F_g = {f_g} N, s = 0.5 m"
            ),
            ..Scene::default()
        };
        s.operating.n_particles = n_p;
        s.operating.v_t_m_per_s = v_t;
        s.operating.f_g_n = f_g;
        s.operating.travel_m = 0.5;
        Some(s)
    }
}

/// SPEC §2.5: (n_p, v_T in m/s, F_g in N) of tests 1…13.
pub const PAPER_TESTS: [(usize, f64, f64); 13] = [
    (30, 0.12, 300.0),
    (10, 0.12, 300.0),
    (20, 0.12, 300.0),
    (40, 0.12, 300.0),
    (50, 0.12, 300.0),
    (10, 0.04, 300.0),
    (10, 0.08, 300.0),
    (10, 0.16, 300.0),
    (10, 0.20, 300.0),
    (10, 0.12, 100.0),
    (10, 0.12, 200.0),
    (10, 0.12, 400.0),
    (10, 0.12, 500.0),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_characters_from_one() {
        let t = "a = 1\nµb = 2\n";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 6), (2, 1));
        // 'b' sits after the two-byte 'µ'.
        assert_eq!(line_col(t, 8), (2, 2));
    }

    #[test]
    fn hardening_without_plasticity_is_rejected() {
        let e = Scene::parse("effects = [\"hardening\"]\n", "t", "t").unwrap_err();
        assert!(e.to_string().contains("plasticity"), "{e}");
    }
}
