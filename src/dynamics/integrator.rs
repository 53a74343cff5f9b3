//! The ROS2 W-method (Verwer, Spee, Blom, Hundsdorfer 1999), two stages,
//! L-stable (γ = 1 + 1/√2), with the Jacobian structure of the dynamics
//! system, an embedded first-order error estimate, and cubic Hermite dense
//! output.
//!
//! ```text
//! (I − γτJ)·k1 = f(t_n, y_n)
//! (I − γτJ)·k2 = f(t_n + τ, y_n + τ·k1) − 2·k1
//! y_{n+1} = y_n + 3/2·τ·k1 + 1/2·τ·k2,   error = τ/2·(k1 + k2)
//! ```
//! ROS2 is a W-method: it is of order 2 for **any** matrix J (in standard
//! form b = (1/2, 1/2), α21 = 1, γ21 = −2γ, so b2·α21 = 1/2 and
//! γ + b2·γ21 = 0), so J needs only to capture the stiff part. Time enters
//! as a state with a zero Jacobian column (allowed for W-methods).
//!
//! State layout: `y = [z2, ż2, Q, Φ_0, …, Φ_{n−1}]` with `Q = ∫F_N dt` and
//! Φ_k the rolling angle of particle k. [`StructuredJacobian`] holds the
//! entries ∂ż2'/∂z2, ∂ż2'/∂ż2, the Q row (= m2 times the ż2 row, so that the
//! linear invariant `m2·ż2 − Q + m2·g·t` is conserved exactly by the
//! scheme) and ∂Φ_k'/∂z2.
//!
//! A step works only on the state components listed in `idx` (z2, ż2, Q and
//! the rolling angles of the particles under or at the footprint): the
//! other rolling angles have f = 0 and a zero Jacobian row, so the step
//! leaves them unchanged, and skipping them makes a step cost O(particles
//! at the footprint) whatever the number of particles on the disc.

/// γ of ROS2.
pub const GAMMA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

/// Jacobian approximation with the structure of the dynamics system.
#[derive(Debug, Clone, Default)]
pub struct StructuredJacobian {
    /// ∂z̈2/∂z2 = Σ q_k·dF_k/dh / m2, 1/s².
    pub dacc_dz_per_s2: f64,
    /// ∂z̈2/∂ż2 = Σ F_load,k·∂q_k/∂ż2 / m2, 1/s.
    pub dacc_dv_per_s: f64,
    /// m2, kg (the Q row is m2 times the ż2 row).
    pub mass_kg: f64,
    /// ∂Φ_k'/∂z2 per particle, 1/(m·s).
    pub dphi_dz: Vec<f64>,
}

/// Solves `(I − gh·J)·k = rhs` in place (gh = γ·τ) for the components
/// `idx` (which start with 0, 1, 2). O(idx.len()), no allocation.
pub fn solve_w(j: &StructuredJacobian, gh: f64, idx: &[usize], rhs: &mut [f64]) {
    let (a, b) = (j.dacc_dz_per_s2, j.dacc_dv_per_s);
    let (rz, rv) = (rhs[0], rhs[1]);
    let kv = (rv + gh * a * rz) / (1.0 - gh * b - gh * gh * a);
    let kz = rz + gh * kv;
    rhs[0] = kz;
    rhs[1] = kv;
    rhs[2] += gh * j.mass_kg * (a * kz + b * kv);
    for &i in &idx[3..] {
        rhs[i] += gh * j.dphi_dz[i - 3] * kz;
    }
}

/// Work buffers of one step.
#[derive(Debug, Clone, Default)]
pub struct Ros2Work {
    k1: Vec<f64>,
    k2: Vec<f64>,
    ytmp: Vec<f64>,
}

impl Ros2Work {
    /// z2 (component 0) of the second stage's argument `y + τ·k1` of the
    /// last step, m.
    pub fn stage_z2_m(&self) -> f64 {
        self.ytmp[0]
    }

    /// Buffers for an n-dimensional state.
    pub fn new(n: usize) -> Self {
        Ros2Work {
            k1: vec![0.0; n],
            k2: vec![0.0; n],
            ytmp: vec![0.0; n],
        }
    }
}

/// One ROS2 step of size `tau` from `(t, y)` with `f0 = f(t, y)`; writes
/// `y_new` and the error estimate `err` at the components `idx` (sorted,
/// starting with 0, 1, 2; the others are neither read nor written).
/// `rhs(t, y, dy)` evaluates f at least at `idx`.
#[allow(clippy::too_many_arguments)]
pub fn ros2_step<F>(
    t: f64,
    tau: f64,
    idx: &[usize],
    y: &[f64],
    f0: &[f64],
    jac: &StructuredJacobian,
    work: &mut Ros2Work,
    y_new: &mut [f64],
    err: &mut [f64],
    mut rhs: F,
) where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    let n = y.len();
    let gh = GAMMA * tau;
    let Ros2Work { k1, k2, ytmp } = work;
    for &i in idx {
        k1[i] = f0[i];
    }
    solve_w(jac, gh, idx, &mut k1[..n]);
    for &i in idx {
        ytmp[i] = y[i] + tau * k1[i];
    }
    rhs(t + tau, &ytmp[..n], &mut k2[..n]);
    for &i in idx {
        k2[i] -= 2.0 * k1[i];
    }
    solve_w(jac, gh, idx, &mut k2[..n]);
    for &i in idx {
        y_new[i] = y[i] + tau * (1.5 * k1[i] + 0.5 * k2[i]);
        err[i] = 0.5 * tau * (k1[i] + k2[i]);
    }
}

/// Cubic Hermite interpolation at `s = (t − t0)/τ ∈ [0, 1]` of one
/// component with values `y0`, `y1` and derivatives `f0`, `f1`.
#[inline]
pub fn hermite(s: f64, tau: f64, y0: f64, f0: f64, y1: f64, f1: f64) -> f64 {
    let s2 = s * s;
    let s3 = s2 * s;
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = -2.0 * s3 + 3.0 * s2;
    let h11 = s3 - s2;
    h00 * y0 + h10 * tau * f0 + h01 * y1 + h11 * tau * f1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Oscillator z'' = −ω²z (+ Q, Φ rows) integrated with a deliberately
    /// wrong Jacobian: ROS2 stays second order (W-method property).
    fn run(n_steps: usize, jac_scale: f64) -> f64 {
        let w2 = 4.0;
        let jac = StructuredJacobian {
            dacc_dz_per_s2: -w2 * jac_scale,
            dacc_dv_per_s: 0.0,
            mass_kg: 1.0,
            dphi_dz: vec![0.3 * jac_scale],
        };
        let rhs = |_t: f64, y: &[f64], dy: &mut [f64]| {
            dy[0] = y[1];
            dy[1] = -w2 * y[0];
            dy[2] = -w2 * y[0];
            dy[3] = 1.0 + 0.5 * y[0];
        };
        let mut y = vec![1.0, 0.0, 0.0, 0.0];
        let mut f = vec![0.0; 4];
        let mut yn = vec![0.0; 4];
        let mut e = vec![0.0; 4];
        let mut work = Ros2Work::new(4);
        let t_end = 1.0;
        let tau = t_end / n_steps as f64;
        for i in 0..n_steps {
            let t = i as f64 * tau;
            let r = rhs;
            r(t, &y, &mut f);
            ros2_step(
                t,
                tau,
                &[0, 1, 2, 3],
                &y,
                &f,
                &jac,
                &mut work,
                &mut yn,
                &mut e,
                rhs,
            );
            y.copy_from_slice(&yn);
        }
        // Linear invariant v − Q stays exactly 0 (consistent Q row).
        assert!((y[1] - y[2]).abs() < 1e-12);
        (y[0] - (2.0 * t_end).cos()).abs()
    }

    #[test]
    fn second_order_for_exact_and_inexact_jacobians() {
        for scale in [1.0, 0.0, 0.37] {
            let e1 = run(200, scale);
            let e2 = run(400, scale);
            let order = (e1 / e2).log2();
            assert!((order - 2.0).abs() < 0.15, "scale {scale}: order {order}");
        }
    }

    #[test]
    fn l_stable_on_a_very_stiff_decay() {
        // y' = −1e8·y with the exact Jacobian and a step 1e6 times the time
        // constant: the amplification factor is ≈ 0.
        let jac = StructuredJacobian {
            dacc_dz_per_s2: 0.0,
            dacc_dv_per_s: -1e8,
            mass_kg: 1.0,
            dphi_dz: vec![],
        };
        let rhs = |_t: f64, y: &[f64], dy: &mut [f64]| {
            dy[0] = 0.0;
            dy[1] = -1e8 * y[1];
            dy[2] = -1e8 * y[1];
        };
        let y = [0.0, 1.0, 0.0];
        let mut f = [0.0; 3];
        let r = rhs;
        r(0.0, &y, &mut f);
        let mut yn = [0.0; 3];
        let mut e = [0.0; 3];
        ros2_step(
            0.0,
            1e-2,
            &[0, 1, 2],
            &y,
            &f,
            &jac,
            &mut Ros2Work::new(3),
            &mut yn,
            &mut e,
            rhs,
        );
        assert!(yn[1].abs() < 1e-5, "{}", yn[1]);
    }

    #[test]
    fn hermite_is_exact_for_cubics() {
        let p = |t: f64| 1.0 + 2.0 * t - t * t + 0.5 * t * t * t;
        let dp = |t: f64| 2.0 - 2.0 * t + 1.5 * t * t;
        let (t0, tau) = (0.3, 0.7);
        for s in [0.0, 0.25, 0.5, 0.9, 1.0] {
            let v = hermite(s, tau, p(t0), dp(t0), p(t0 + tau), dp(t0 + tau));
            assert!((v - p(t0 + s * tau)).abs() < 1e-14);
        }
    }
}
