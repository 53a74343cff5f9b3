//! The W-methods of the dynamics integrator ([`Method`]): ROS2 (the
//! default) and ROS34PW2, both L-stable, with the Jacobian structure of the
//! dynamics system, an embedded error estimate, and cubic Hermite dense
//! output.
//!
//! **ROS2** (Verwer, Spee, Blom, Hundsdorfer 1999), two stages,
//! γ = 1 + 1/√2, embedded first-order estimate:
//! ```text
//! (I − γτJ)·k1 = f(t_n, y_n)
//! (I − γτJ)·k2 = f(t_n + τ, y_n + τ·k1) − 2·k1
//! y_{n+1} = y_n + 3/2·τ·k1 + 1/2·τ·k2,   error = τ/2·(k1 + k2)
//! ```
//! ROS2 is a W-method: it is of order 2 for **any** matrix J (in standard
//! form b = (1/2, 1/2), α21 = 1, γ21 = −2γ, so b2·α21 = 1/2 and
//! γ + b2·γ21 = 0), so J needs only to capture the stiff part.
//!
//! **ROS34PW2** (J. Rang, L. Angermann, "New Rosenbrock W-methods of order
//! 3 for partial differential algebraic equations of index 1", BIT Numer.
//! Math. 45 (2005) 761–787): four stages, W-method of order 3 with an
//! embedded solution of order 2, stiffly accurate, L-stable
//! (γ = 0.4358665215…). In the standard form with α, Γ (diagonal γ) and
//! b of the paper,
//! ```text
//! (I − γτJ)·k_i = τ·f(t_n + α_i·τ, y_n + Σ_j α_ij·k_j) + τ·J·Σ_j γ_ij·k_j,
//! y_{n+1} = y_n + Σ_i b_i·k_i,
//! ```
//! taken in the transformed variables u_i = Σ_j Γ_ij·k_j, so J is never
//! multiplied ([`Tableau`]). The W-method conditions up to order 3 (which
//! hold for any J) are checked on the coefficients in the tests.
//!
//! Time enters as a state with a zero Jacobian column (allowed for
//! W-methods), so the stage times are t_n + α_i·τ and no ∂f/∂t is needed.
//!
//! State layout: `y = [z2, ż2, Q, Φ_0, …, Φ_{n−1}]` with `Q = ∫F_N dt` and
//! Φ_k the rolling angle of particle k. [`StructuredJacobian`] holds the
//! entries ∂ż2'/∂z2, ∂ż2'/∂ż2, the Q row (= m2 times the ż2 row, so that the
//! linear invariant `m2·ż2 − Q + m2·g·t` is conserved exactly by either
//! scheme: w = m2·ż2 − Q has wᵀ·J = 0 and wᵀ·f = −m2·g, so every stage
//! adds −m2·g·(its weight)·τ and the weights sum to 1) and ∂Φ_k'/∂z2.
//!
//! A step works only on the state components listed in `idx` (z2, ż2, Q and
//! the rolling angles of the particles under or at the footprint): the
//! other rolling angles have f = 0 and a zero Jacobian row, so the step
//! leaves them unchanged, and skipping them makes a step cost O(particles
//! at the footprint) whatever the number of particles on the disc.

use serde::{Deserialize, Serialize};

/// The W-method of the integrator (scene key `integrator.method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// ROS2: two stages, order 2, first-order error estimate (two
    /// right-hand-side evaluations per step with the step-end evaluation).
    #[default]
    Ros2,
    /// ROS34PW2: four stages, order 3, second-order error estimate (four
    /// evaluations per step with the step-end evaluation).
    Ros34pw2,
}

impl Method {
    /// The scene-file name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Ros2 => "ros2",
            Method::Ros34pw2 => "ros34pw2",
        }
    }

    /// Right-hand-side evaluations inside a step (the stages after the
    /// first, which uses f at the step start).
    pub fn stage_evaluations(self) -> usize {
        match self {
            Method::Ros2 => 1,
            Method::Ros34pw2 => 3,
        }
    }

    /// The factor of the next step size after a step with scaled error
    /// norm `e`: `0.9·e^(−1/(p̂+1))` with p̂ the order of the embedded
    /// solution (the estimate is O(τ^(p̂+1))), clamped to [0.2, 5].
    pub fn step_factor(self, e: f64) -> f64 {
        let e = e.max(1e-10);
        let f = match self {
            Method::Ros2 => 0.9 / e.sqrt(),
            Method::Ros34pw2 => 0.9 / e.cbrt(),
        };
        f.clamp(0.2, 5.0)
    }
}

/// γ of ROS2.
const GAMMA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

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

/// A four-stage W-method in the standard form of the module docs, with
/// the coefficients as published.
#[derive(Debug, Clone, Copy)]
pub struct Tableau {
    /// α_ij (strictly lower triangular).
    pub alpha: [[f64; 4]; 4],
    /// γ_ij below the diagonal.
    pub gamma_lower: [[f64; 4]; 4],
    /// The diagonal γ.
    pub gamma: f64,
    /// Weights b_i of the solution.
    pub b: [f64; 4],
    /// Weights b̂_i of the embedded solution.
    pub b_hat: [f64; 4],
}

/// ROS34PW2 (Rang & Angermann 2005, module docs), the coefficients as
/// tabulated in the paper; the W-method order conditions are checked in
/// the tests.
// The digits as printed in the paper (some beyond f64 precision).
#[allow(clippy::excessive_precision)]
pub const ROS34PW2: Tableau = Tableau {
    alpha: [
        [0.0, 0.0, 0.0, 0.0],
        [8.717_330_430_169_180_1e-1, 0.0, 0.0, 0.0],
        [
            8.445_706_001_536_942_3e-1,
            -1.129_906_423_648_418_5e-1,
            0.0,
            0.0,
        ],
        [0.0, 0.0, 1.0, 0.0],
    ],
    gamma_lower: [
        [0.0, 0.0, 0.0, 0.0],
        [-8.717_330_430_169_180_1e-1, 0.0, 0.0, 0.0],
        [
            -9.033_805_701_304_408_2e-1,
            5.418_067_238_809_532_6e-2,
            0.0,
            0.0,
        ],
        [
            2.421_238_070_609_534_6e-1,
            -1.223_250_583_904_514_7,
            5.452_602_553_351_021_4e-1,
            0.0,
        ],
    ],
    gamma: 4.358_665_215_084_590_0e-1,
    b: [
        2.421_238_070_609_534_6e-1,
        -1.223_250_583_904_514_7,
        1.545_260_255_335_102_0,
        4.358_665_215_084_590_0e-1,
    ],
    b_hat: [
        3.781_090_314_581_936_9e-1,
        -9.604_229_221_242_317_8e-2,
        0.5,
        2.179_332_607_542_295_0e-1,
    ],
};

/// A [`Tableau`] in the transformed variables K_i = u_i/(γτ),
/// u_i = Σ_j Γ_ij·k_j (the form of [`ros2_step`]):
/// ```text
/// (I − γτJ)·K_i = f(t + α_i·τ, y + τ·Σ_j a_ij·K_j) + Σ_j c_ij·K_j
/// y_{n+1} = y + τ·Σ_j m_j·K_j,   error = τ·Σ_j e_j·K_j
/// ```
/// with a = γ·α·Γ⁻¹, c = γ·(diag(1/γ) − Γ⁻¹), m = γ·bᵀ·Γ⁻¹, e = γ·(b − b̂)ᵀ·Γ⁻¹.
#[derive(Debug, Clone)]
struct Transformed {
    gamma: f64,
    a: [[f64; 4]; 4],
    c: [[f64; 4]; 4],
    m: [f64; 4],
    e: [f64; 4],
    /// Stage time fractions α_i = Σ_j α_ij.
    alpha_sum: [f64; 4],
}

impl Transformed {
    fn new(tab: &Tableau) -> Self {
        let g = tab.gamma;
        let mut gm = tab.gamma_lower;
        for (i, row) in gm.iter_mut().enumerate() {
            row[i] = g;
        }
        // Γ⁻¹ of the lower-triangular Γ by forward substitution.
        let mut inv = [[0.0; 4]; 4];
        for j in 0..4 {
            for i in j..4 {
                let mut s = if i == j { 1.0 } else { 0.0 };
                for (l, inv_l) in inv.iter().enumerate().take(i).skip(j) {
                    s -= gm[i][l] * inv_l[j];
                }
                inv[i][j] = s / gm[i][i];
            }
        }
        let mut a = [[0.0; 4]; 4];
        let mut c = [[0.0; 4]; 4];
        let (mut m, mut e) = ([0.0; 4], [0.0; 4]);
        for i in 0..4 {
            for j in 0..4 {
                a[i][j] = g * (0..4).map(|l| tab.alpha[i][l] * inv[l][j]).sum::<f64>();
                c[i][j] = if i == j { 0.0 } else { -g * inv[i][j] };
            }
            m[i] = g * (0..4).map(|l| tab.b[l] * inv[l][i]).sum::<f64>();
            e[i] = g
                * (0..4)
                    .map(|l| (tab.b[l] - tab.b_hat[l]) * inv[l][i])
                    .sum::<f64>();
        }
        Transformed {
            gamma: g,
            a,
            c,
            m,
            e,
            alpha_sum: tab.alpha.map(|row| row.iter().sum()),
        }
    }
}

/// Work buffers of one step of a [`Method`].
#[derive(Debug, Clone)]
pub struct StepWork {
    /// The transformed tableau of a four-stage method (None: ROS2).
    w: Option<Transformed>,
    /// The stage vectors.
    k: Vec<Vec<f64>>,
    ytmp: Vec<f64>,
    z2_low_m: f64,
}

impl StepWork {
    /// Buffers of `method` for an n-dimensional state.
    pub fn new(method: Method, n: usize) -> Self {
        let (w, stages) = match method {
            Method::Ros2 => (None, 2),
            Method::Ros34pw2 => (Some(Transformed::new(&ROS34PW2)), 4),
        };
        StepWork {
            w,
            k: vec![vec![0.0; n]; stages],
            ytmp: vec![0.0; n],
            z2_low_m: f64::INFINITY,
        }
    }

    /// The smallest z2 (component 0) of the stage arguments of the last
    /// step (the points inside the step where f was evaluated), m.
    pub fn stage_z2_min_m(&self) -> f64 {
        self.z2_low_m
    }

    /// One step of size `tau` from `(t, y)` with `f0 = f(t, y)`; writes
    /// `y_new` and the error estimate `err` at the components `idx`
    /// (sorted, starting with 0, 1, 2; the others are neither read nor
    /// written). `rhs(stage, t, y, dy)` evaluates f at least at `idx`;
    /// `stage` counts the evaluations inside the step from 0 (up to
    /// [`Method::stage_evaluations`]).
    #[allow(clippy::too_many_arguments)]
    pub fn step<F>(
        &mut self,
        t: f64,
        tau: f64,
        idx: &[usize],
        y: &[f64],
        f0: &[f64],
        jac: &StructuredJacobian,
        y_new: &mut [f64],
        err: &mut [f64],
        rhs: F,
    ) where
        F: FnMut(usize, f64, &[f64], &mut [f64]),
    {
        match self.w.take() {
            None => ros2_step(t, tau, idx, y, f0, jac, self, y_new, err, rhs),
            Some(w) => {
                w_step(&w, t, tau, idx, y, f0, jac, self, y_new, err, rhs);
                self.w = Some(w);
            }
        }
    }
}

/// One ROS2 step (see [`StepWork::step`]).
#[allow(clippy::too_many_arguments)]
fn ros2_step<F>(
    t: f64,
    tau: f64,
    idx: &[usize],
    y: &[f64],
    f0: &[f64],
    jac: &StructuredJacobian,
    work: &mut StepWork,
    y_new: &mut [f64],
    err: &mut [f64],
    mut rhs: F,
) where
    F: FnMut(usize, f64, &[f64], &mut [f64]),
{
    let n = y.len();
    let gh = GAMMA * tau;
    let StepWork {
        k, ytmp, z2_low_m, ..
    } = work;
    let (k1, k2) = k.split_at_mut(1);
    let (k1, k2) = (&mut k1[0], &mut k2[0]);
    for &i in idx {
        k1[i] = f0[i];
    }
    solve_w(jac, gh, idx, &mut k1[..n]);
    for &i in idx {
        ytmp[i] = y[i] + tau * k1[i];
    }
    *z2_low_m = ytmp[0];
    rhs(0, t + tau, &ytmp[..n], &mut k2[..n]);
    for &i in idx {
        k2[i] -= 2.0 * k1[i];
    }
    solve_w(jac, gh, idx, &mut k2[..n]);
    for &i in idx {
        y_new[i] = y[i] + tau * (1.5 * k1[i] + 0.5 * k2[i]);
        err[i] = 0.5 * tau * (k1[i] + k2[i]);
    }
}

/// One step of a four-stage W-method in transformed form (see
/// [`StepWork::step`]).
#[allow(clippy::too_many_arguments)]
fn w_step<F>(
    w: &Transformed,
    t: f64,
    tau: f64,
    idx: &[usize],
    y: &[f64],
    f0: &[f64],
    jac: &StructuredJacobian,
    work: &mut StepWork,
    y_new: &mut [f64],
    err: &mut [f64],
    mut rhs: F,
) where
    F: FnMut(usize, f64, &[f64], &mut [f64]),
{
    let n = y.len();
    let gh = w.gamma * tau;
    let StepWork {
        k, ytmp, z2_low_m, ..
    } = work;
    *z2_low_m = f64::INFINITY;
    for s in 0..4 {
        let (done, rest) = k.split_at_mut(s);
        let ks = &mut rest[0];
        if s == 0 {
            for &i in idx {
                ks[i] = f0[i];
            }
        } else {
            for &i in idx {
                let mut v = y[i];
                for (j, kj) in done.iter().enumerate() {
                    v += tau * w.a[s][j] * kj[i];
                }
                ytmp[i] = v;
            }
            *z2_low_m = z2_low_m.min(ytmp[0]);
            rhs(s - 1, t + w.alpha_sum[s] * tau, &ytmp[..n], &mut ks[..n]);
            for &i in idx {
                let mut v = ks[i];
                for (j, kj) in done.iter().enumerate() {
                    v += w.c[s][j] * kj[i];
                }
                ks[i] = v;
            }
        }
        solve_w(jac, gh, idx, &mut ks[..n]);
    }
    for &i in idx {
        let (mut dy, mut de) = (0.0, 0.0);
        for (s, ks) in k.iter().enumerate() {
            dy += w.m[s] * ks[i];
            de += w.e[s] * ks[i];
        }
        y_new[i] = y[i] + tau * dy;
        err[i] = tau * de;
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

    /// Oscillator z'' = −ω²z (+ Q row, and a rolling-angle row with an
    /// explicit time dependence) integrated with a deliberately wrong
    /// Jacobian (`jac_scale` ≠ 1) over t ∈ [0, 1]: the error of z2 and of
    /// the angle at t = 1. `embedded`: propagate the embedded solution
    /// `y_new − err` instead.
    fn run(method: Method, n_steps: usize, jac_scale: f64, embedded: bool) -> f64 {
        let w2 = 4.0;
        let jac = StructuredJacobian {
            dacc_dz_per_s2: -w2 * jac_scale,
            dacc_dv_per_s: 0.0,
            mass_kg: 1.0,
            dphi_dz: vec![0.3 * jac_scale],
        };
        let rhs = |t: f64, y: &[f64], dy: &mut [f64]| {
            dy[0] = y[1];
            dy[1] = -w2 * y[0];
            dy[2] = -w2 * y[0];
            dy[3] = 1.0 + 0.5 * y[0] + (3.0 * t).cos();
        };
        let mut y = vec![1.0, 0.0, 0.0, 0.0];
        let mut f = vec![0.0; 4];
        let mut yn = vec![0.0; 4];
        let mut e = vec![0.0; 4];
        let mut work = StepWork::new(method, 4);
        let t_end = 1.0;
        let tau = t_end / n_steps as f64;
        for i in 0..n_steps {
            let t = i as f64 * tau;
            rhs(t, &y, &mut f);
            work.step(
                t,
                tau,
                &[0, 1, 2, 3],
                &y,
                &f,
                &jac,
                &mut yn,
                &mut e,
                |_, t, y, dy| rhs(t, y, dy),
            );
            for i in 0..4 {
                y[i] = if embedded { yn[i] - e[i] } else { yn[i] };
            }
        }
        // Linear invariant v − Q (m2 = 1, g = 0) stays 0 to round-off
        // (consistent Q row).
        assert!((y[1] - y[2]).abs() < 1e-12, "{method:?}: {}", y[1] - y[2]);
        let phi = t_end + (2.0 * t_end).sin() / 4.0 + (3.0 * t_end).sin() / 3.0;
        (y[0] - (2.0 * t_end).cos()).abs().max((y[3] - phi).abs())
    }

    fn order(method: Method, n: usize, scale: f64, embedded: bool) -> f64 {
        let e1 = run(method, n, scale, embedded);
        let e2 = run(method, 2 * n, scale, embedded);
        (e1 / e2).log2()
    }

    #[test]
    fn ros2_is_second_order_for_exact_and_inexact_jacobians() {
        for scale in [1.0, 0.0, 0.37] {
            let p = order(Method::Ros2, 200, scale, false);
            assert!((p - 2.0).abs() < 0.15, "scale {scale}: order {p}");
        }
    }

    #[test]
    fn ros34pw2_is_third_order_with_a_second_order_embedded_solution() {
        for scale in [1.0, 0.0, 0.37, -0.8] {
            let p = order(Method::Ros34pw2, 100, scale, false);
            assert!((p - 3.0).abs() < 0.15, "scale {scale}: order {p}");
            let p = order(Method::Ros34pw2, 100, scale, true);
            assert!((p - 2.0).abs() < 0.15, "scale {scale}: embedded order {p}");
        }
    }

    /// The W-method order conditions of ROS34PW2 (any J; trees with the
    /// J-nodes weighted by the full Γ): order 3 for b, order 2 for b̂,
    /// and stiff accuracy (b = last row of α + Γ).
    #[test]
    fn ros34pw2_coefficients_satisfy_the_w_method_order_conditions() {
        let t = &ROS34PW2;
        let mut g = t.gamma_lower;
        for (i, row) in g.iter_mut().enumerate() {
            row[i] = t.gamma;
        }
        let mul = |m: &[[f64; 4]; 4], v: &[f64; 4]| {
            let mut r = [0.0; 4];
            for i in 0..4 {
                r[i] = (0..4).map(|j| m[i][j] * v[j]).sum();
            }
            r
        };
        let dot = |a: &[f64; 4], b: &[f64; 4]| (0..4).map(|i| a[i] * b[i]).sum::<f64>();
        let one = [1.0; 4];
        let a1 = mul(&t.alpha, &one);
        let g1 = mul(&g, &one);
        let a1sq = a1.map(|x| x * x);
        for (w, p) in [(&t.b, 3), (&t.b_hat, 2)] {
            let mut conds = vec![(dot(w, &one), 1.0), (dot(w, &a1), 0.5), (dot(w, &g1), 0.0)];
            if p == 3 {
                conds.extend([
                    (dot(w, &a1sq), 1.0 / 3.0),
                    (dot(w, &mul(&t.alpha, &a1)), 1.0 / 6.0),
                    (dot(w, &mul(&t.alpha, &g1)), 0.0),
                    (dot(w, &mul(&g, &a1)), 0.0),
                    (dot(w, &mul(&g, &g1)), 0.0),
                ]);
            }
            for (i, (v, want)) in conds.iter().enumerate() {
                assert!(
                    (v - want).abs() < 1e-14,
                    "order {p}, condition {i}: {v} ≠ {want}"
                );
            }
        }
        for (j, bj) in t.b.iter().enumerate() {
            assert!((bj - (t.alpha[3][j] + g[3][j])).abs() < 1e-15, "{j}");
        }
    }

    #[test]
    fn both_methods_are_l_stable_on_a_very_stiff_decay() {
        // y' = −1e8·y with the exact Jacobian and a step 1e6 times the time
        // constant: the amplification factor is ≈ 0 (R(∞) = 0).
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
        for method in [Method::Ros2, Method::Ros34pw2] {
            let y = [0.0, 1.0, 0.0];
            let mut f = [0.0; 3];
            rhs(0.0, &y, &mut f);
            let mut yn = [0.0; 3];
            let mut e = [0.0; 3];
            StepWork::new(method, 3).step(
                0.0,
                1e-2,
                &[0, 1, 2],
                &y,
                &f,
                &jac,
                &mut yn,
                &mut e,
                |_, t, y, dy| rhs(t, y, dy),
            );
            assert!(yn[1].abs() < 1e-5, "{method:?}: {}", yn[1]);
        }
    }

    #[test]
    fn ros34pw2_stays_bounded_on_a_stiff_oscillator() {
        // z'' = −1e8·z − 1e3·ż with the exact Jacobian, 100 steps of
        // τ·√1e8 = 100: the solution decays instead of blowing up.
        let jac = StructuredJacobian {
            dacc_dz_per_s2: -1e8,
            dacc_dv_per_s: -1e3,
            mass_kg: 1.0,
            dphi_dz: vec![],
        };
        let rhs = |_t: f64, y: &[f64], dy: &mut [f64]| {
            dy[0] = y[1];
            dy[1] = -1e8 * y[0] - 1e3 * y[1];
            dy[2] = dy[1];
        };
        let mut y = [1.0, 0.0, 0.0];
        let (mut f, mut yn, mut e) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        let mut work = StepWork::new(Method::Ros34pw2, 3);
        for i in 0..100 {
            let t = i as f64 * 1e-2;
            rhs(t, &y, &mut f);
            work.step(
                t,
                1e-2,
                &[0, 1, 2],
                &y,
                &f,
                &jac,
                &mut yn,
                &mut e,
                |_, t, y, dy| rhs(t, y, dy),
            );
            y = yn;
        }
        assert!(y[0].abs() < 1e-6 && (y[1] * 1e-4).abs() < 1e-6, "{y:?}");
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
