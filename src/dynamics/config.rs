//! Parameters of a dynamics run ([`SimConfig`]) and the switchable model
//! effects ([`Effects`]). Every field has the docs/model.md §2 default; a scene file
//! embeds a `SimConfig` (serde, unknown fields rejected).

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::integrator::Method;
use super::DynamicsError;
use crate::ranges;
use serde::{Deserialize, Serialize};

/// Which model effects run (docs/model.md §4: "simulate only the effects a scene
/// calls for"). Every flag defaults to on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Effects {
    /// Eq. 2 load/unload weighting `q`; off: q = 1 (the full loading force).
    pub load_unload_weighting: bool,
    /// Rolling of loaded particles (λ = 0.5, ω_x, ω_y from the gap); off:
    /// every particle slides with the disc (λ = 0) and its orientation
    /// vector r stays frozen (it still turns with the disc about z).
    pub rolling: bool,
    /// 30° chamfers at inlet and outlet; off: the gap is z2 everywhere under
    /// the footprint (and the inlet restraint compares with z2).
    pub chamfers: bool,
    /// Inlet restraint (docs/model.md §2.3); off: particles always enter.
    pub inlet_restraint: bool,
    /// At re-entry (θ > θ_max) draw a new radius, orientation and alignment;
    /// off: the particle is only rotated back by Δθ, keeping radius and rotation.
    pub reentry_redraw: bool,
    /// Redraw the orientation of particles that do not fit under the initial
    /// gap (counted); off: keep the literal start.
    pub initial_overlap_redraw: bool,
    /// Record per-particle histories (positions, rotations, λ, forces, Δz2);
    /// off: only the time series and the summary.
    pub particle_histories: bool,
    /// What a particle held at the inlet edge carries (with `inlet_restraint`).
    pub inlet_hold_load: InletHoldLoad,
}

/// The load on a particle held at the inlet edge (docs/model.md §2.3,
/// "Inlet restraint"; the argument for the default is given there).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InletHoldLoad {
    /// `F_k = q_k·F_load(h_edge, r_k)` at the edge gap `h_edge = z2 + full
    /// chamfer rise`: the held particle is squeezed between the disc and the
    /// chamfer edge and carries the specimen like any loaded particle.
    #[default]
    EdgeGap,
    /// A held particle carries nothing: it only waits in front of the inlet
    /// until the edge gap lets it in.
    None,
}

impl InletHoldLoad {
    /// The scene-file name.
    pub fn name(self) -> &'static str {
        match self {
            InletHoldLoad::EdgeGap => "edge_gap",
            InletHoldLoad::None => "none",
        }
    }
}

/// How contact flips (onset and release of one particle) and the
/// re-entries far from the footprint meet the integrator's steps
/// (docs/validation/scaling.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventSteps {
    /// A flip is applied inside the step at its located time, to the flipped
    /// particle alone (its force is continuous there), and the step is
    /// retaken once with it; the error estimate decides the step length.
    /// Re-entries away from the footprint do not end a step. The cost per
    /// simulated second then follows the particles at the footprint.
    #[default]
    InStep,
    /// Every flip and every positional event ends the step (the step is
    /// retaken up to the event): cost ∝ n_p² with many particles.
    Exact,
}

impl EventSteps {
    /// The scene-file name.
    pub fn name(self) -> &'static str {
        match self {
            EventSteps::InStep => "in_step",
            EventSteps::Exact => "exact",
        }
    }
}

/// Thresholds of the physical sanity flags of a run's summary
/// ([`super::output::Sanity`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SanityLimits {
    /// Largest share of the loaded particle-force evaluations that may lie
    /// beyond the library's last force point before the run is flagged.
    pub max_extrapolated_fraction: f64,
    /// Largest share of the specimen footprint area that may lie outside
    /// the particle sector (never passed by a particle) before the run is
    /// flagged.
    pub max_uncovered_footprint_fraction: f64,
}

impl Default for SanityLimits {
    fn default() -> Self {
        SanityLimits {
            max_extrapolated_fraction: ranges::DEFAULT_MAX_EXTRAPOLATED_FRACTION,
            max_uncovered_footprint_fraction: ranges::DEFAULT_MAX_UNCOVERED_FOOTPRINT_FRACTION,
        }
    }
}

impl Default for Effects {
    fn default() -> Self {
        Effects {
            load_unload_weighting: true,
            rolling: true,
            chamfers: true,
            inlet_restraint: true,
            reentry_redraw: true,
            initial_overlap_redraw: true,
            particle_histories: true,
            inlet_hold_load: InletHoldLoad::EdgeGap,
        }
    }
}

/// All parameters of one dynamics run, SI, with the docs/model.md §2 defaults
/// (the paper's test 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Number of particles n_p.
    pub n_particles: usize,
    /// Tangential disc velocity under the specimen centre v_T, m/s.
    pub v_t_m_per_s: f64,
    /// Dead-weight load F_g, N (also sets the mass m2 = F_g/g).
    pub f_g_n: f64,
    /// Disc travel under the specimen centre s, m; simulated time s / v_T.
    pub travel_m: f64,
    /// Random seed (ChaCha8, one stream per particle).
    pub seed: u64,
    /// Relative tolerance of the integrator; the absolute tolerances are
    /// `rtol` times the scales 1 mm (z2), 0.3 m/s (ż2), m2·0.3 m/s (∫F_N dt)
    /// and 1 rad (rolling angles).
    pub rtol: f64,
    /// Initial gap height h0(0) = z2(0), m.
    pub h0_initial_m: f64,
    /// Initial specimen velocity ż2(0), m/s.
    pub h0dot_initial_m_per_s: f64,
    /// Gravitational acceleration g, m/s².
    pub gravity_m_per_s2: f64,
    /// Disc axis (x_c, y_c), m.
    pub disc_centre_m: [f64; 2],
    /// Distance from the disc axis to the specimen centre that defines ω_L = v_T / this, m.
    pub disc_reference_radius_m: f64,
    /// Specimen size along the sliding direction y, m.
    pub specimen_length_y_m: f64,
    /// Specimen size across the sliding direction x, m.
    pub specimen_width_x_m: f64,
    /// Chamfer width in y (inlet and outlet), m.
    pub chamfer_width_m: f64,
    /// Chamfer angle, degrees.
    pub chamfer_angle_deg: f64,
    /// Particle sector inner radius about the disc axis, m.
    pub sector_r_min_m: f64,
    /// Particle sector outer radius, m.
    pub sector_r_max_m: f64,
    /// Particle sector start angle (θ from +x about the disc axis), rad.
    pub sector_theta_min_rad: f64,
    /// Particle sector end angle, rad (re-entry beyond it).
    pub sector_theta_max_rad: f64,
    /// Spacing of the uniformly spaced output times, s.
    pub output_dt_s: f64,
    /// Per-particle histories are recorded at every `history_stride`-th output time.
    pub history_stride: usize,
    /// Travel excluded from the statistics at the start (settling), m.
    pub settle_travel_m: f64,
    /// Largest integrator step, s; `None`: the time the disc needs to move 0.1 mm at r_max.
    pub max_step_s: Option<f64>,
    /// How contact flips and far re-entries meet the steps.
    pub event_steps: EventSteps,
    /// The W-method of the integrator.
    #[serde(skip_serializing_if = "is_ros2")]
    pub method: Method,
    /// The switchable effects.
    pub effects: Effects,
    /// Thresholds of the sanity flags in the summary.
    pub sanity: SanityLimits,
    /// Statistical sample particles (docs/model.md §5.5): the particles
    /// move in bodies of this many members (consecutive indices; the last
    /// body takes the remainder), each body one position and one rolling
    /// state, its force the sum of its members'. 1: every particle is its
    /// own body (the exact model).
    #[serde(skip_serializing_if = "is_one")]
    pub sample_size: usize,
}

fn is_one(k: &usize) -> bool {
    *k == 1
}

fn is_ros2(m: &Method) -> bool {
    *m == Method::Ros2
}

/// A prescribed initial particle state (for [`super::sim::simulate_with`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialParticle {
    /// Distance from the disc axis, m.
    pub rho_m: f64,
    /// Angle about the disc axis (from +x), rad.
    pub theta_rad: f64,
    /// Rotation body → world, row-major.
    pub rot_body_to_world: [[f64; 3]; 3],
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            n_particles: 30,
            v_t_m_per_s: 0.12,
            f_g_n: 300.0,
            travel_m: 0.5,
            seed: 1,
            rtol: 1e-5,
            h0_initial_m: 3.9e-3,
            h0dot_initial_m_per_s: 0.0,
            gravity_m_per_s2: 9.81,
            disc_centre_m: [-0.1, 0.0],
            disc_reference_radius_m: 0.1,
            specimen_length_y_m: 0.020,
            specimen_width_x_m: 0.030,
            chamfer_width_m: 1.2e-3,
            chamfer_angle_deg: 30.0,
            sector_r_min_m: 0.085,
            sector_r_max_m: 0.1154,
            sector_theta_min_rad: -0.177,
            sector_theta_max_rad: 0.118,
            output_dt_s: 2e-4,
            history_stride: 5,
            settle_travel_m: 0.0,
            max_step_s: None,
            event_steps: EventSteps::InStep,
            method: Method::Ros2,
            effects: Effects::default(),
            sanity: SanityLimits::default(),
            sample_size: 1,
        }
    }
}

impl SimConfig {
    /// Simulated time T = travel / v_T, s.
    pub fn duration_s(&self) -> f64 {
        self.travel_m / self.v_t_m_per_s
    }

    /// Disc angular velocity ω_L = v_T / reference radius, rad/s.
    pub fn omega_l_rad_per_s(&self) -> f64 {
        self.v_t_m_per_s / self.disc_reference_radius_m
    }

    /// Specimen mass m2 = F_g / g, kg.
    pub fn mass_m2_kg(&self) -> f64 {
        self.f_g_n / self.gravity_m_per_s2
    }

    /// The same machine and slurry `factor` times larger in plan
    /// (docs/validation/scaling.md, "Machine scaling"): every length in the
    /// plane of the disc is multiplied by `factor` (the disc axis
    /// `disc_centre_m`, `disc_reference_radius_m`, the specimen's
    /// `specimen_length_y_m` and `specimen_width_x_m`, the chamfer's extent
    /// in plan `chamfer_width_m`, the sector radii `sector_r_min_m` and
    /// `sector_r_max_m`), while the lengths across the gap stay: the
    /// chamfer rise `chamfer_width_m·tan(chamfer_angle_deg)` (the angle is
    /// flattened to keep it) and `h0_initial_m`. The sector angles, v_T (so
    /// ω_L falls as 1/factor and the disc speed at every scaled point is
    /// kept), the travel and every time stay. `n_particles` and `f_g_n` are
    /// multiplied by factor² (rounded to a whole particle), which keeps the
    /// particles per sector area, the load per particle and, through
    /// m2 = F_g/g, the specimen mass per footprint area.
    pub fn scaled_in_plan(&self, factor: f64) -> SimConfig {
        let a = factor * factor;
        let rise = self.chamfer_width_m * self.chamfer_angle_deg.to_radians().tan();
        let chamfer_width_m = self.chamfer_width_m * factor;
        let chamfer_angle_deg = if chamfer_width_m > 0.0 {
            (rise / chamfer_width_m).atan().to_degrees()
        } else {
            self.chamfer_angle_deg
        };
        SimConfig {
            n_particles: (self.n_particles as f64 * a).round() as usize,
            f_g_n: self.f_g_n * a,
            disc_centre_m: self.disc_centre_m.map(|c| c * factor),
            disc_reference_radius_m: self.disc_reference_radius_m * factor,
            specimen_length_y_m: self.specimen_length_y_m * factor,
            specimen_width_x_m: self.specimen_width_x_m * factor,
            chamfer_width_m,
            chamfer_angle_deg,
            sector_r_min_m: self.sector_r_min_m * factor,
            sector_r_max_m: self.sector_r_max_m * factor,
            ..self.clone()
        }
    }

    /// Number of moving bodies: ⌈n_p / sample_size⌉ (n_p when sample_size = 1).
    pub fn n_bodies(&self) -> usize {
        self.n_particles.div_ceil(self.sample_size.max(1))
    }

    /// Checks every parameter; the error names the field and the value.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let bad = |field: &str, value: String, reason: &str| DynamicsError::InvalidConfig {
            field: field.into(),
            value,
            reason: reason.into(),
        };
        let pos = |field: &str, v: f64| -> Result<(), DynamicsError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(field, v.to_string(), "must be finite and > 0"))
            }
        };
        let conv =
            |e: ranges::RangeError| bad(&e.key, e.value, &format!("allowed range {}", e.range));
        let ranged = |r: &ranges::Range, v: f64| r.check(v).map_err(conv);
        ranges::N_PARTICLES
            .check_count_as("n_particles", self.n_particles)
            .map_err(conv)?;
        ranged(&ranges::V_T_M_PER_S, self.v_t_m_per_s)?;
        ranged(&ranges::F_G_N, self.f_g_n)?;
        ranged(&ranges::TRAVEL_M, self.travel_m)?;
        ranged(&ranges::H0_INITIAL_M, self.h0_initial_m)?;
        ranged(&ranges::GRAVITY_M_PER_S2, self.gravity_m_per_s2)?;
        ranged(&ranges::RTOL, self.rtol)?;
        ranged(&ranges::CHAMFER_ANGLE_DEG, self.chamfer_angle_deg)?;
        ranges::MAX_EXTRAPOLATED_FRACTION
            .check_as(
                "sanity.max_extrapolated_fraction",
                self.sanity.max_extrapolated_fraction,
            )
            .map_err(conv)?;
        ranges::MAX_UNCOVERED_FOOTPRINT_FRACTION
            .check_as(
                "sanity.max_uncovered_footprint_fraction",
                self.sanity.max_uncovered_footprint_fraction,
            )
            .map_err(conv)?;
        for (k, v) in self.disc_centre_m.iter().enumerate() {
            ranges::DISC_CENTRE_M
                .check_as(&format!("disc_centre_m[{k}]"), *v)
                .map_err(conv)?;
        }
        pos("disc_reference_radius_m", self.disc_reference_radius_m)?;
        pos("specimen_length_y_m", self.specimen_length_y_m)?;
        pos("specimen_width_x_m", self.specimen_width_x_m)?;
        pos("output_dt_s", self.output_dt_s)?;
        pos("sector_r_min_m", self.sector_r_min_m)?;
        if !self.h0dot_initial_m_per_s.is_finite() {
            return Err(bad(
                "h0dot_initial_m_per_s",
                self.h0dot_initial_m_per_s.to_string(),
                "must be finite",
            ));
        }
        if !(self.chamfer_width_m >= 0.0 && 2.0 * self.chamfer_width_m < self.specimen_length_y_m) {
            return Err(bad(
                "chamfer_width_m",
                self.chamfer_width_m.to_string(),
                "must be ≥ 0 and less than half the specimen length",
            ));
        }
        if !(self.sector_r_max_m.is_finite() && self.sector_r_max_m > self.sector_r_min_m) {
            return Err(bad(
                "sector_r_max_m",
                self.sector_r_max_m.to_string(),
                "must be finite and exceed sector_r_min_m",
            ));
        }
        let half = std::f64::consts::FRAC_PI_2;
        if !(self.sector_theta_min_rad > -half
            && self.sector_theta_max_rad < half
            && self.sector_theta_max_rad > self.sector_theta_min_rad)
        {
            return Err(bad(
                "sector_theta_max_rad",
                format!(
                    "[{}, {}]",
                    self.sector_theta_min_rad, self.sector_theta_max_rad
                ),
                "the sector must satisfy -π/2 < θ_min < θ_max < π/2",
            ));
        }
        if !self.sector_meets_footprint() {
            return Err(bad(
                "sector_r_min_m",
                format!(
                    "ρ ∈ [{}, {}] m, θ ∈ [{}, {}] rad about the disc axis ({}, {}) m",
                    self.sector_r_min_m,
                    self.sector_r_max_m,
                    self.sector_theta_min_rad,
                    self.sector_theta_max_rad,
                    self.disc_centre_m[0],
                    self.disc_centre_m[1]
                ),
                "the particle sector never passes under the specimen footprint \
                 (|x| ≤ specimen_width_x_m/2, |y| ≤ specimen_length_y_m/2 about the origin): \
                 no particle could ever touch the specimen; move the sector or the disc centre",
            ));
        }
        if self.history_stride == 0 {
            return Err(bad("history_stride", "0".into(), "must be ≥ 1"));
        }
        if self.sample_size == 0 || self.sample_size > self.n_particles {
            return Err(bad(
                "sample_size",
                self.sample_size.to_string(),
                &format!(
                    "the members per sample particle must lie in 1 … n_particles = {} \
                     (1: the exact model)",
                    self.n_particles
                ),
            ));
        }
        if !(self.settle_travel_m >= 0.0 && self.settle_travel_m < self.travel_m) {
            return Err(bad(
                "settle_travel_m",
                self.settle_travel_m.to_string(),
                "must lie in [0, travel_m)",
            ));
        }
        if let Some(h) = self.max_step_s {
            pos("max_step_s", h)?;
        }
        let duration = self.duration_s();
        let n_out = duration / self.output_dt_s;
        let (lo_n, hi_n) = (
            ranges::MIN_OUTPUT_SAMPLES as f64,
            ranges::MAX_OUTPUT_SAMPLES as f64,
        );
        if !(n_out >= lo_n && n_out <= hi_n) {
            return Err(bad(
                "output_dt_s",
                self.output_dt_s.to_string(),
                &format!(
                    "gives {n_out:.3e} output times over the run of {duration:.4e} s (travel_m / \
                     v_t_m_per_s); allowed range [{:.3e}, {:.3e}] s ({} to {:e} samples)",
                    duration / hi_n,
                    duration / lo_n,
                    ranges::MIN_OUTPUT_SAMPLES,
                    hi_n
                ),
            ));
        }
        if self.effects.particle_histories {
            let n_hist = (n_out / self.history_stride as f64 + 1.0) * self.n_particles as f64;
            if n_hist > ranges::MAX_HISTORY_SAMPLES as f64 {
                return Err(bad(
                    "n_particles",
                    self.n_particles.to_string(),
                    &format!(
                        "with {n_out:.3e} output times and history_stride {} the particle \
                         histories would hold {n_hist:.3e} samples (at most {:e}); raise \
                         output_dt_s or history_stride, lower n_particles, or switch off the \
                         particle histories",
                        self.history_stride,
                        ranges::MAX_HISTORY_SAMPLES as f64
                    ),
                ));
            }
        }
        Ok(())
    }
}

impl SimConfig {
    /// Whether the annular particle sector (ρ ∈ [r_min, r_max], θ ∈
    /// [θ_min, θ_max] about the disc axis) passes under the specimen
    /// footprint anywhere: checked on 257 radii across the sector.
    pub fn sector_meets_footprint(&self) -> bool {
        let t = super::tribometer::Tribometer::new(self);
        let n = 256;
        (0..=n).any(|k| {
            let rho = self.sector_r_min_m
                + (self.sector_r_max_m - self.sector_r_min_m) * k as f64 / n as f64;
            t.footprint_intervals(rho).iter().any(|iv| {
                iv.theta_out_rad > self.sector_theta_min_rad
                    && iv.theta_in_rad < self.sector_theta_max_rad
            })
        })
    }
}

impl InitialParticle {
    /// Checks the values; `i` is the index in the list (for the message).
    pub fn validate(&self, i: usize) -> Result<(), DynamicsError> {
        let m = nalgebra::Matrix3::from_fn(|r, c| self.rot_body_to_world[r][c]);
        let orth = (m * m.transpose() - nalgebra::Matrix3::identity()).norm();
        if !(self.rho_m > 0.0)
            || !self.theta_rad.is_finite()
            || !(orth < 1e-9)
            || !(m.determinant() > 0.0)
        {
            return Err(DynamicsError::InvalidConfig {
                field: format!("initial_particles[{i}]"),
                value: format!("{self:?}"),
                reason: "needs rho_m > 0, finite theta_rad and a proper rotation matrix".into(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaled_in_plan_keeps_the_gap_lengths_the_speed_and_the_load_per_particle() {
        let base = SimConfig::default();
        let l = (10_000.0f64 / 30.0).sqrt();
        let c = base.scaled_in_plan(l);
        c.validate().unwrap();
        assert_eq!(c.n_particles, 10_000);
        assert!((c.f_g_n / c.n_particles as f64 - 10.0).abs() < 1e-9);
        assert!((c.mass_m2_kg() / base.mass_m2_kg() - l * l).abs() < 1e-9);
        let (t0, t) = (
            super::super::tribometer::Tribometer::new(&base),
            super::super::tribometer::Tribometer::new(&c),
        );
        // The disc speed at the specimen centre and at scaled points is kept.
        for (x, y) in [(0.0, 0.0), (0.01, -0.008), (-0.014, 0.009)] {
            let (v0, v) = (
                t0.disc_velocity_v1_m_per_s(x, y),
                t.disc_velocity_v1_m_per_s(x * l, y * l),
            );
            assert!((v[0] - v0[0]).abs() < 1e-12 && (v[1] - v0[1]).abs() < 1e-12);
        }
        // The chamfer rise is a gap length: kept, over l times the extent.
        assert!((t.full_rise_m() - t0.full_rise_m()).abs() < 1e-15);
        assert!((t.chamfer_rise_m(-0.0094 * l) - t0.chamfer_rise_m(-0.0094)).abs() < 1e-15);
        assert_eq!(c.h0_initial_m, base.h0_initial_m);
        assert_eq!(c.duration_s(), base.duration_s());
        // Sector and footprint scale together: the same intervals in θ.
        let (iv0, iv) = (t0.footprint_intervals(0.1), t.footprint_intervals(0.1 * l));
        assert_eq!(iv0.len(), iv.len());
        assert!((iv0[0].theta_in_rad - iv[0].theta_in_rad).abs() < 1e-12);
        // Without chamfers the angle is left alone, and factor 1 is the identity.
        let flat = SimConfig {
            chamfer_width_m: 0.0,
            ..SimConfig::default()
        };
        assert_eq!(flat.scaled_in_plan(2.0).chamfer_angle_deg, 30.0);
        let same = base.scaled_in_plan(1.0);
        assert!((same.chamfer_angle_deg - 30.0).abs() < 1e-12);
        assert_eq!(
            SimConfig {
                chamfer_angle_deg: 30.0,
                ..same
            },
            base
        );
    }

    #[test]
    fn dead_weight_range_admits_test_1_load_per_particle_at_10_000_particles() {
        let mut c = SimConfig::default().scaled_in_plan((10_000.0f64 / 30.0).sqrt());
        c.f_g_n = 1e5;
        c.validate().unwrap();
        c.f_g_n = 2e6;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("f_g_n") && e.contains("allowed range"), "{e}");
    }
}
