//! The typed description of one indentation job (docs/model.md §1.2), shared by the
//! FE pipeline (prepare, run, post) and the solver backends.
//!
//! Inside the program everything is SI. The decks work in mm–N–MPa (better
//! conditioned); the conversion happens only where a deck or a mesh file is
//! written or read, and every such file names its units.

use serde::{Deserialize, Serialize};

/// Constitutive law of the deformable block.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(tag = "law", rename_all = "snake_case")]
pub enum Material {
    /// Linear elastic only (used for the Hertz reference).
    Elastic {
        /// Young's modulus, Pa.
        e_pa: f64,
        /// Poisson's ratio.
        nu: f64,
    },
    /// J2 plasticity, perfectly plastic with yield stress `sigma0_pa`.
    PerfectPlastic {
        /// Young's modulus, Pa.
        e_pa: f64,
        /// Poisson's ratio.
        nu: f64,
        /// Yield stress, Pa.
        sigma0_pa: f64,
    },
    /// J2 plasticity with Johnson–Cook hardening without rate and
    /// temperature terms: σ_y = A + B·ε_p^n.
    JohnsonCook {
        /// Young's modulus, Pa.
        e_pa: f64,
        /// Poisson's ratio.
        nu: f64,
        /// A, Pa.
        a_pa: f64,
        /// B, Pa.
        b_pa: f64,
        /// n (dimensionless).
        n: f64,
    },
}

impl Material {
    /// Body 1 of docs/model.md §1.2: copper, E = 110 GPa, ν = 0.3, σ0 = 314 MPa.
    pub fn copper() -> Self {
        Material::PerfectPlastic {
            e_pa: 110e9,
            nu: 0.3,
            sigma0_pa: 314e6,
        }
    }

    /// Body 2 of docs/model.md §1.2: case-hardened 16MnCr5, E = 210 GPa, ν = 0.3,
    /// σ_y = 588 MPa + 680 MPa·ε_p^0.4.
    pub fn steel_16mncr5() -> Self {
        Material::JohnsonCook {
            e_pa: 210e9,
            nu: 0.3,
            a_pa: 588e6,
            b_pa: 680e6,
            n: 0.4,
        }
    }

    /// Young's modulus, Pa.
    pub fn e_pa(&self) -> f64 {
        match *self {
            Material::Elastic { e_pa, .. }
            | Material::PerfectPlastic { e_pa, .. }
            | Material::JohnsonCook { e_pa, .. } => e_pa,
        }
    }

    /// Poisson's ratio.
    pub fn nu(&self) -> f64 {
        match *self {
            Material::Elastic { nu, .. }
            | Material::PerfectPlastic { nu, .. }
            | Material::JohnsonCook { nu, .. } => nu,
        }
    }

    /// Initial yield stress, Pa (infinite for the elastic law).
    pub fn initial_yield_pa(&self) -> f64 {
        match *self {
            Material::Elastic { .. } => f64::INFINITY,
            Material::PerfectPlastic { sigma0_pa, .. } => sigma0_pa,
            Material::JohnsonCook { a_pa, .. } => a_pa,
        }
    }
}

/// The rigid indenter's lower surface in the rotated frame, sampled on a
/// regular grid: `height_m[iy * nx + ix]` is the height above the
/// particle's lowest point at `(x0_m + ix·dx_m, y0_m + iy·dy_m)`; the
/// lowest point (first contact) sits at x = y = 0. Where the ray misses the
/// particle the value is [`HeightField::MISS_M`].
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct HeightField {
    /// Points along x.
    pub nx: usize,
    /// Points along y.
    pub ny: usize,
    /// x of the first column, m.
    pub x0_m: f64,
    /// y of the first row, m.
    pub y0_m: f64,
    /// Spacing along x, m.
    pub dx_m: f64,
    /// Spacing along y, m.
    pub dy_m: f64,
    /// Heights, m, row-major (y outer, x inner).
    pub height_m: Vec<f64>,
}

impl HeightField {
    /// Value stored where a ray misses the particle: 1 m, far above any gap.
    pub const MISS_M: f64 = 1.0;

    /// A square `n`×`n` grid centred on the origin, spanning
    /// `[-half_width_m, half_width_m]²` (spacing `2·half_width_m/(n−1)` m),
    /// holding `height_m` (row-major, x fastest; `n ≥ 2`).
    pub fn centred_square(half_width_m: f64, n: usize, height_m: Vec<f64>) -> Self {
        let d = 2.0 * half_width_m / (n - 1) as f64;
        HeightField {
            nx: n,
            ny: n,
            x0_m: -half_width_m,
            y0_m: -half_width_m,
            dx_m: d,
            dy_m: d,
            height_m,
        }
    }
}

/// Geometry and grading of the deformable block's mesh. The block occupies
/// `[-half_width, half_width]² × [-depth, 0]`, its top face z = 0 touches
/// the indenter's lowest point at the origin. The element size is
/// `h_fine + grading·ρ` (ρ = distance from the origin), capped at `h_max`,
/// and at most `h_cover + grading·ρ_c` (ρ_c = distance from the rigid
/// contact set that the mesh resolves, see
/// [`crate::fe::backend::contact_cover`]) when `cover_cells` > 0.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct MeshSpec {
    /// Half-width of the block in x and y, m.
    pub half_width_m: f64,
    /// Depth of the block, m.
    pub depth_m: f64,
    /// Element size at the first contact point, m.
    pub h_fine_m: f64,
    /// Growth of the element size with distance (dimensionless).
    pub grading: f64,
    /// Largest element size, m.
    pub h_max_m: f64,
    /// Most surface cells of the contact cover (0: no cover, the size grows
    /// from the first contact point alone).
    #[serde(default)]
    pub cover_cells: usize,
}

/// The exact lower surface of a posed convex particle as planes: H(x, y) =
/// max_i (a_i·x + b_i·y + c_i) over its down-facing hull faces (the job's
/// frame, lowest point at the origin; equal to the ray-cast height field at
/// every grid node). Finite-strain decks press the smoothed surface
/// H_ε = ε·ln Σ_i exp(plane_i/ε) (docs/model.md §1.2): C∞, between H and
/// H + ε·ln m, so that the contact normal turns smoothly when a contact point
/// slides across a hull edge on the deformed surface.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct HullPlanes {
    /// (a, b, c) per plane: the slopes ∂z/∂x, ∂z/∂y (dimensionless) and the
    /// height at x = y = 0, m.
    pub planes: Vec<[f64; 3]>,
    /// Smoothing length ε, m.
    pub smoothing_m: f64,
}

impl HullPlanes {
    /// H(x, y) = the largest plane at (x, y), m (x, y in m).
    pub fn height_m(&self, x_m: f64, y_m: f64) -> f64 {
        self.planes
            .iter()
            .map(|[a, b, c]| a * x_m + b * y_m + c)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Kinematics of the block: small strain (geometrically linear, contact
/// gap at the reference x, y) or finite strain (total Lagrangian,
/// multiplicative plasticity with logarithmic elastic strain, contact gap on
/// the deformed surface). Only the dolfinx backend has finite strain.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Kinematics {
    /// Small strain.
    #[default]
    Small,
    /// Finite strain.
    Finite,
}

impl Kinematics {
    /// True for small strain (which is left out of serialised job inputs,
    /// so job hashes of small-strain jobs are those without the key).
    pub fn is_small(&self) -> bool {
        *self == Kinematics::Small
    }

    /// `"small"` or `"finite"`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Kinematics::Small => "small",
            Kinematics::Finite => "finite",
        }
    }
}

impl std::str::FromStr for Kinematics {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "small" => Ok(Kinematics::Small),
            "finite" => Ok(Kinematics::Finite),
            o => Err(format!("unknown kinematics `{o}` (small, finite)")),
        }
    }
}

/// Load stepping and nonlinear-solver settings of one job.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Control {
    /// Stop when the reaction force reaches this, N.
    pub force_target_n: f64,
    /// Stop when the indentation depth reaches this, m.
    pub depth_max_m: f64,
    /// Number of equal depth increments planned to reach `depth_max_m`
    /// (the solver may cut steps and stops early at the force target).
    pub n_steps: usize,
    /// Penalty stiffness as a multiple of E/h_fine.
    pub penalty_factor: f64,
    /// Relative residual tolerance of Newton.
    pub newton_rtol: f64,
    /// Newton iterations before a step is cut.
    pub max_newton_its: usize,
    /// Step halvings allowed per step before the job fails.
    pub max_cutbacks: usize,
    /// Kinematics of the block (absent in JSON = small strain).
    #[serde(default, skip_serializing_if = "Kinematics::is_small")]
    pub kinematics: Kinematics,
    /// Largest first depth increment, m (0: 1/8 of `depth_max_m / n_steps`).
    #[serde(default)]
    pub first_step_m: f64,
    /// Largest increment as a fraction of the depth reached (0: no cap
    /// beyond `depth_max_m / n_steps`).
    #[serde(default)]
    pub max_step_per_depth: f64,
    /// Meshes of a banded finite-strain job (0 or 1: one mesh; see
    /// [`crate::fe::bands`]; absent in JSON when 0, which keeps the hashes
    /// of single-mesh jobs).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub mesh_bands: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// One recorded load step of a job.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct StepRecord {
    /// Indentation depth (rigid-body displacement of the indenter), m.
    pub depth_m: f64,
    /// Reaction force on the indenter, N.
    pub force_n: f64,
    /// Contact area (penetrating part of the top surface), m².
    pub area_m2: f64,
    /// Newton iterations of this step.
    pub newton_its: usize,
    /// Step halvings needed for this step.
    pub cutbacks: usize,
}
