//! Particle sampling (docs/model.md §2.3, Eq. 4) and the kinematic state of one
//! particle between events.

use super::tribometer::FootprintInterval;
use crate::orient::rotation_star;
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Motion type λ of docs/model.md §2.3 (plus the inlet hold).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// λ = 0: carried by the disc (gap larger than the particle's height).
    Carried,
    /// λ = 0.5: rolling between the bodies (loaded).
    Rolling,
    /// λ = 1: held at the inlet edge (neither advanced nor rotated, i.e. at
    /// rest with the specimen), taller than the gap there and therefore
    /// loaded: squeezed between the disc and the inlet chamfer edge (see
    /// the "inlet hold" model choice in [`crate::dynamics`]).
    Held,
}

impl Motion {
    /// λ of docs/model.md §2.3: 0 carried, 0.5 rolling, 1 held (the kinematics of a
    /// held particle, v = v2 = 0 and ω_z = ω_2z = 0, are those of λ = 1).
    pub fn lambda(self) -> f64 {
        match self {
            Motion::Carried => 0.0,
            Motion::Rolling => 0.5,
            Motion::Held => 1.0,
        }
    }
}

/// Sector bounds for sampling (docs/model.md §2.1).
#[derive(Debug, Clone, Copy)]
pub struct Sector {
    /// r_min, m.
    pub r_min_m: f64,
    /// r_max, m.
    pub r_max_m: f64,
    /// θ_min, rad.
    pub theta_min_rad: f64,
    /// θ_max, rad.
    pub theta_max_rad: f64,
}

/// Radius about the disc axis of Eq. 4: `r = sqrt((r_max² − r_min²)·ξ1 + r_min²)`, m.
pub fn sample_radius_eq4(s: &Sector, xi1: f64) -> f64 {
    ((s.r_max_m * s.r_max_m - s.r_min_m * s.r_min_m) * xi1 + s.r_min_m * s.r_min_m).sqrt()
}

/// Angle about the disc axis of Eq. 4: `θ = (θ_max − θ_min)·ξ2 + θ_min`, rad.
pub fn sample_theta_eq4(s: &Sector, xi2: f64) -> f64 {
    (s.theta_max_rad - s.theta_min_rad) * xi2 + s.theta_min_rad
}

/// Rotation of Eq. 4: `α = 2π·ξ3`, `β = arccos(2ξ4 − 1) − π/2`, `γ = 2π·ξ5`,
/// `R = R_z(γ)·R*(α, β)` (body → world). Uniform on SO(3)'s orientation vectors.
pub fn sample_rotation_eq4(xi3: f64, xi4: f64, xi5: f64) -> Matrix3<f64> {
    let tau = std::f64::consts::TAU;
    let alpha = tau * xi3;
    let beta = (2.0 * xi4 - 1.0).clamp(-1.0, 1.0).acos() - std::f64::consts::FRAC_PI_2;
    let gamma = tau * xi5;
    rot_z(gamma) * rotation_star(alpha, beta)
}

/// R_z(φ) (counter-clockwise about +z).
#[inline]
pub fn rot_z(phi: f64) -> Matrix3<f64> {
    let (s, c) = phi.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Draws a rotation (ξ3, ξ4, ξ5) from `rng`.
pub fn draw_rotation(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    let (a, b, c) = (
        rng.random::<f64>(),
        rng.random::<f64>(),
        rng.random::<f64>(),
    );
    sample_rotation_eq4(a, b, c)
}

/// The kinematic state of one particle, anchored at time `t_anchor_s`:
/// between events its centre turns about the disc axis at
/// `omega_pos_rad_per_s` and (when rolling) it rolls by the angle Φ
/// (an ODE state) about the radial direction `e_ρ(θ_anchor)`.
#[derive(Debug, Clone)]
pub struct ParticleState {
    /// Distance from the disc axis ρ, m (constant between redraws).
    pub rho_m: f64,
    /// θ at the anchor time, rad.
    pub theta_anchor_rad: f64,
    /// Anchor time, s.
    pub t_anchor_s: f64,
    /// Angular speed of the centre about the disc axis, rad/s ((1 − λ)·ω_L; 0 when held).
    pub omega_pos_rad_per_s: f64,
    /// Rotation body → world at the anchor time.
    pub rot_anchor: Matrix3<f64>,
    /// Motion type.
    pub motion: Motion,
    /// Footprint intervals of the circle of radius ρ.
    pub intervals: Vec<FootprintInterval>,
    /// Under the footprint and free to move (false while held at the inlet edge)?
    pub in_footprint: bool,
    /// Time of the next scheduled positional event, s.
    pub next_event_t_s: f64,
    /// Facet hint for the weights.
    pub facet_hint: usize,
    /// Segment hint for the force inversion.
    pub segment_hint: usize,
    /// Hysteresis of the contact event, m.
    pub hysteresis_m: f64,
    /// The particle's random stream.
    pub rng: ChaCha8Rng,
}

impl ParticleState {
    /// θ(t), rad.
    #[inline]
    pub fn theta_rad(&self, t_s: f64) -> f64 {
        self.theta_anchor_rad + self.omega_pos_rad_per_s * (t_s - self.t_anchor_s)
    }

    /// The rolling axis e_ρ(θ_anchor) (world, horizontal unit vector).
    #[inline]
    pub fn roll_axis(&self) -> [f64; 2] {
        let (s, c) = self.theta_anchor_rad.sin_cos();
        [c, s]
    }

    /// Orientation vector r = Rᵀ·e_z (body frame) for rolling angle `phi`
    /// (0 when not rolling): `r = R_aᵀ·(−sinΦ·u_y, sinΦ·u_x, cosΦ)`.
    #[inline]
    pub fn r_body(&self, phi: f64) -> Vector3<f64> {
        self.r_body_of(&self.rot_anchor, phi)
    }

    /// [`Self::r_body`] of a body that moves with this one from its own
    /// anchor rotation `anchor` (a member of a sample particle).
    #[inline]
    pub fn r_body_of(&self, anchor: &Matrix3<f64>, phi: f64) -> Vector3<f64> {
        anchor.transpose() * self.roll_column(phi)
    }

    /// The world-frame vector `R_roll(Φ)ᵀ·e_z = (−sinΦ·u_y, sinΦ·u_x, cosΦ)`
    /// that [`Self::r_body_of`] turns into the body frame of an anchor
    /// (e_z when not rolling): the same for every body moving with this one.
    #[inline]
    pub fn roll_column(&self, phi: f64) -> Vector3<f64> {
        if self.motion == Motion::Rolling && phi != 0.0 {
            let [ux, uy] = self.roll_axis();
            let (s, c) = phi.sin_cos();
            Vector3::new(-s * uy, s * ux, c)
        } else {
            Vector3::z()
        }
    }

    /// Rotation body → world at time t with rolling angle `phi`.
    pub fn rotation(&self, t_s: f64, phi: f64) -> Matrix3<f64> {
        self.rotation_of(&self.rot_anchor, t_s, phi)
    }

    /// [`Self::rotation`] of a body that moves with this one from its own
    /// anchor rotation `anchor` (a member of a sample particle).
    pub fn rotation_of(&self, anchor: &Matrix3<f64>, t_s: f64, phi: f64) -> Matrix3<f64> {
        let spin = match self.motion {
            Motion::Held => 0.0,
            _ => self.omega_pos_rad_per_s * (t_s - self.t_anchor_s),
        };
        let roll = if self.motion == Motion::Rolling {
            let [ux, uy] = self.roll_axis();
            Rotation3::from_axis_angle(&Unit::new_unchecked(Vector3::new(ux, uy, 0.0)), phi)
                .into_inner()
        } else {
            Matrix3::identity()
        };
        rot_z(spin) * roll * anchor
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampled_rotation_has_r_of_alpha_beta_and_is_orthonormal() {
        let r = sample_rotation_eq4(0.2, 0.7, 0.4);
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-13);
        let alpha = std::f64::consts::TAU * 0.2;
        let beta = (2.0f64 * 0.7 - 1.0).acos() - std::f64::consts::FRAC_PI_2;
        let rv = r.transpose() * Vector3::z();
        assert!((rv - crate::orient::r_from_angles(alpha, beta)).norm() < 1e-13);
        // β = ±π/2 endpoints stay finite.
        for xi4 in [0.0, 1.0] {
            let r = sample_rotation_eq4(0.3, xi4, 0.1);
            assert!(r.iter().all(|x| x.is_finite()));
        }
    }

    #[test]
    fn radius_sampling_is_uniform_in_area() {
        let s = Sector {
            r_min_m: 0.085,
            r_max_m: 0.1154,
            theta_min_rad: -0.177,
            theta_max_rad: 0.118,
        };
        assert!((sample_radius_eq4(&s, 0.0) - 0.085).abs() < 1e-15);
        assert!((sample_radius_eq4(&s, 1.0) - 0.1154).abs() < 1e-15);
        let rm = sample_radius_eq4(&s, 0.5);
        assert!((rm * rm - 0.5 * (0.085f64.powi(2) + 0.1154f64.powi(2))).abs() < 1e-15);
        assert_eq!(sample_theta_eq4(&s, 0.0), -0.177);
    }
}
