//! Descriptive statistics for reports: summaries (mean, std, quartiles),
//! Student-t confidence intervals across seeds, a Gaussian kernel density
//! estimate, and the density of a non-negative quantity with a point mass
//! at 0 (reflection-corrected KDE).
//!
//! The t quantile comes from the Student-t CDF written with the regularised
//! incomplete beta function `I_x(a, b)` (continued fraction, Lentz's
//! method), inverted by bisection — no tables.

use serde::{Deserialize, Serialize};

/// Summary of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1 in the denominator; 0 for n = 1).
    pub std: f64,
    /// Smallest value.
    pub min: f64,
    /// First quartile (linear interpolation between order statistics).
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// Third quartile.
    pub q3: f64,
    /// Largest value.
    pub max: f64,
}

impl Summary {
    /// The summary of no value: n = 0, every statistic NaN.
    pub const EMPTY: Summary = Summary {
        n: 0,
        mean: f64::NAN,
        std: f64::NAN,
        min: f64::NAN,
        q1: f64::NAN,
        median: f64::NAN,
        q3: f64::NAN,
        max: f64::NAN,
    };

    /// Summarises `x` (non-finite values are ignored). `None` when no
    /// finite value is left.
    pub fn of(x: &[f64]) -> Option<Summary> {
        let mut v: Vec<f64> = x.iter().copied().filter(|a| a.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = if n > 1 {
            v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Some(Summary {
            n,
            mean,
            std: var.sqrt(),
            min: v[0],
            q1: quantile_sorted(&v, 0.25),
            median: quantile_sorted(&v, 0.5),
            q3: quantile_sorted(&v, 0.75),
            max: v[n - 1],
        })
    }
}

/// Quantile `p` ∈ [0, 1] of sorted data (type 7: linear interpolation).
pub fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = (sorted.len() - 1) as f64 * p.clamp(0.0, 1.0);
    let i = h.floor() as usize;
    let f = h - i as f64;
    if i + 1 < sorted.len() {
        sorted[i] + f * (sorted[i + 1] - sorted[i])
    } else {
        sorted[i]
    }
}

/// A two-sided confidence interval of a mean.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanInterval {
    /// Number of values.
    pub n: usize,
    /// Sample mean.
    pub mean: f64,
    /// Half width `t_{1−α/2, n−1} · s / √n` (NaN for n < 2).
    pub half_width: f64,
    /// Confidence level, e.g. 0.95.
    pub level: f64,
}

impl MeanInterval {
    /// Student-t interval of the mean of `x` at confidence `level`.
    pub fn t_interval(x: &[f64], level: f64) -> Option<MeanInterval> {
        let s = Summary::of(x)?;
        let half_width = if s.n >= 2 {
            student_t_quantile(0.5 + level / 2.0, (s.n - 1) as f64) * s.std / (s.n as f64).sqrt()
        } else {
            f64::NAN
        };
        Some(MeanInterval {
            n: s.n,
            mean: s.mean,
            half_width,
            level,
        })
    }

    /// Lower bound.
    pub fn lo(&self) -> f64 {
        self.mean - self.half_width
    }

    /// Upper bound.
    pub fn hi(&self) -> f64 {
        self.mean + self.half_width
    }
}

/// ln Γ(x) for x > 0 (Lanczos approximation, g = 7, 9 terms; ~1e-15 relative).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection formula.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised incomplete beta function I_x(a, b), 0 ≤ x ≤ 1.
pub fn incomplete_beta(x: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    // The continued fraction converges fast for x < (a+1)/(a+b+2); use the
    // symmetry I_x(a,b) = 1 − I_{1−x}(b,a) otherwise.
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_continued_fraction(x, a, b) / a
    } else {
        1.0 - ln_front.exp() * beta_continued_fraction(1.0 - x, b, a) / b
    }
}

/// Smallest magnitude Lentz's method lets a partial denominator take.
const LENTZ_TINY: f64 = 1e-300;

/// One step of the modified Lentz method with partial numerator `num`:
/// updates the running ratios `c`, `d` (kept away from 0) and returns the
/// factor `c·d` the continued fraction is multiplied by.
fn lentz_step(num: f64, c: &mut f64, d: &mut f64) -> f64 {
    *d = 1.0 + num * *d;
    if d.abs() < LENTZ_TINY {
        *d = LENTZ_TINY;
    }
    *c = 1.0 + num / *c;
    if c.abs() < LENTZ_TINY {
        *c = LENTZ_TINY;
    }
    *d = 1.0 / *d;
    *d * *c
}

/// Continued fraction of the incomplete beta function (modified Lentz).
fn beta_continued_fraction(x: f64, a: f64, b: f64) -> f64 {
    let mut c = 1.0;
    let mut d = 1.0 - (a + b) * x / (a + 1.0);
    if d.abs() < LENTZ_TINY {
        d = LENTZ_TINY;
    }
    d = 1.0 / d;
    let mut f = d;
    for m in 1..500 {
        let m = m as f64;
        // Even step.
        let num = m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m));
        f *= lentz_step(num, &mut c, &mut d);
        // Odd step.
        let num = -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0));
        let delta = lentz_step(num, &mut c, &mut d);
        f *= delta;
        if (delta - 1.0).abs() < 1e-15 {
            break;
        }
    }
    f
}

/// Student-t CDF with `df` degrees of freedom.
pub fn student_t_cdf(t: f64, df: f64) -> f64 {
    let x = df / (df + t * t);
    let tail = 0.5 * incomplete_beta(x, df / 2.0, 0.5);
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// Quantile of the Student-t distribution: the t with CDF(t) = p.
///
/// Bisection on [`student_t_cdf`] rather than statrs' `StudentsT`
/// (0.19): its `inverse_cdf` misses the normal limit 1.95996 at df = 1e6
/// by more than 1e-4 (it fails `t_quantiles_match_the_textbook_values`).
pub fn student_t_quantile(p: f64, df: f64) -> f64 {
    if !(p > 0.0 && p < 1.0) {
        return f64::NAN;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, df);
    }
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while student_t_cdf(hi, df) < p {
        hi *= 2.0;
        if hi > 1e12 {
            return f64::INFINITY;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * hi.max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Gaussian kernel density estimate of `x` on `n_points` points spanning
/// [min − 3h, max + 3h], with Silverman's bandwidth
/// `h = 0.9·min(s, IQR/1.34)·n^{-1/5}` (a small positive floor for
/// constant data). Returns (points, density); the density integrates to 1.
/// Kept here: statrs' density estimators are k-nearest-neighbour ones
/// (adaptive bandwidth from a k-d tree), not this fixed-bandwidth kernel.
pub fn kde(x: &[f64], n_points: usize) -> (Vec<f64>, Vec<f64>) {
    let Some(s) = Summary::of(x) else {
        return (Vec::new(), Vec::new());
    };
    let h = silverman_bandwidth(&s);
    let (a, b) = (s.min - 3.0 * h, s.max + 3.0 * h);
    let n_points = n_points.max(2);
    let pts: Vec<f64> = (0..n_points)
        .map(|i| a + (b - a) * i as f64 / (n_points - 1) as f64)
        .collect();
    let norm = 1.0 / (s.n as f64 * h * (2.0 * std::f64::consts::PI).sqrt());
    let finite: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    let dens = pts
        .iter()
        .map(|&p| {
            finite
                .iter()
                .map(|&v| (-0.5 * ((p - v) / h).powi(2)).exp())
                .sum::<f64>()
                * norm
        })
        .collect();
    (pts, dens)
}

/// Law of a non-negative quantity with a point mass at 0 (e.g. F_N, which is
/// exactly 0 while no particle is loaded): `zero_fraction·δ(0) + density`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ZeroAtomDensity {
    /// Share of the values that are ≤ 0 (the atom at 0).
    pub zero_fraction: f64,
    /// Number of values (finite ones).
    pub n: usize,
    /// Gaussian kernel bandwidth (Silverman's rule on the positive values).
    pub bandwidth: f64,
    /// Points from 0 to max + 3·bandwidth.
    pub x: Vec<f64>,
    /// Density of the positive part at `x`, reflected at 0 so it has no mass
    /// below 0 and no boundary dip; it integrates to `1 − zero_fraction`.
    pub density: Vec<f64>,
}

/// [`ZeroAtomDensity`] of `x` on `n_points` points: the values ≤ 0 form the
/// atom, the positive ones a Gaussian KDE with the reflection boundary
/// correction at 0, `f(y) = (1 − p0)/(n₊h) Σ [φ((y − xᵢ)/h) + φ((y + xᵢ)/h)]`
/// for y ≥ 0. `None` without finite values; with no positive value the
/// density is empty and the atom is 1.
pub fn density_with_zero_atom(x: &[f64], n_points: usize) -> Option<ZeroAtomDensity> {
    let finite: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return None;
    }
    let pos: Vec<f64> = finite.iter().copied().filter(|&v| v > 0.0).collect();
    let n = finite.len();
    let zero_fraction = (n - pos.len()) as f64 / n as f64;
    let Some(s) = Summary::of(&pos) else {
        return Some(ZeroAtomDensity {
            zero_fraction,
            n,
            bandwidth: 0.0,
            x: Vec::new(),
            density: Vec::new(),
        });
    };
    let h = silverman_bandwidth(&s);
    let b = s.max + 3.0 * h;
    let n_points = n_points.max(2);
    let pts: Vec<f64> = (0..n_points)
        .map(|i| b * i as f64 / (n_points - 1) as f64)
        .collect();
    let norm = (1.0 - zero_fraction) / (pos.len() as f64 * h * (2.0 * std::f64::consts::PI).sqrt());
    let density = pts
        .iter()
        .map(|&y| {
            pos.iter()
                .map(|&v| {
                    (-0.5 * ((y - v) / h).powi(2)).exp() + (-0.5 * ((y + v) / h).powi(2)).exp()
                })
                .sum::<f64>()
                * norm
        })
        .collect();
    Some(ZeroAtomDensity {
        zero_fraction,
        n,
        bandwidth: h,
        x: pts,
        density,
    })
}

/// Silverman's bandwidth `0.9·min(s, IQR/1.34)·n^{-1/5}` with a small
/// positive floor for constant data.
fn silverman_bandwidth(s: &Summary) -> f64 {
    let spread = s.std.min((s.q3 - s.q1) / 1.34);
    let spread = if spread > 0.0 { spread } else { s.std };
    let scale = s.max.abs().max(s.min.abs()).max(1e-300);
    (0.9 * spread * (s.n as f64).powf(-0.2)).max(1e-6 * scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exponential(1) sample by its quantiles, plus `zeros` exact zeros.
    fn exponential_with_zeros(n: usize, zeros: usize) -> Vec<f64> {
        let mut v: Vec<f64> = (0..n)
            .map(|i| -(1.0 - (i as f64 + 0.5) / n as f64).ln())
            .collect();
        v.extend(std::iter::repeat_n(0.0, zeros));
        v
    }

    #[test]
    fn zero_atom_density_has_no_mass_below_zero_and_no_boundary_dip() {
        // 20 % zeros, the rest Exponential(1): the law is 0.2·δ(0) + 0.8·e^{−y}.
        let x = exponential_with_zeros(4000, 1000);
        let d = density_with_zero_atom(&x, 800).unwrap();
        assert!((d.zero_fraction - 0.2).abs() < 1e-12);
        assert_eq!(d.x[0], 0.0);
        assert!(d.x.iter().all(|&y| y >= 0.0) && d.density.iter().all(|&f| f >= 0.0));
        let dx = d.x[1] - d.x[0];
        let mass: f64 = d.density.windows(2).map(|w| 0.5 * (w[0] + w[1]) * dx).sum();
        assert!(
            (mass + d.zero_fraction - 1.0).abs() < 2e-3,
            "total mass {mass}"
        );
        // At 0 the true density is 0.8; a plain KDE gives about half of it
        // (and puts mass below 0), the reflected one is close.
        assert!((d.density[0] - 0.8).abs() < 0.12, "f(0) = {}", d.density[0]);
        let pos: Vec<f64> = x.iter().copied().filter(|&v| v > 0.0).collect();
        let (p, plain) = kde(&pos, 800);
        let at0 = p.iter().position(|&y| y >= 0.0).unwrap();
        assert!(plain[at0] < 0.65, "plain KDE at 0: {}", plain[at0]);
        // Away from the boundary both follow 0.8·e^{−y}.
        let i = d.x.iter().position(|&y| y >= 2.0).unwrap();
        let expect = 0.8 * (-d.x[i]).exp();
        assert!(
            (d.density[i] - expect).abs() < 0.1 * expect,
            "{} vs {expect}",
            d.density[i]
        );
    }

    #[test]
    fn zero_atom_density_edge_cases() {
        let d = density_with_zero_atom(&[0.0, 0.0, f64::NAN], 50).unwrap();
        assert_eq!(d.zero_fraction, 1.0);
        assert!(d.density.is_empty());
        assert!(density_with_zero_atom(&[], 50).is_none());
        let d = density_with_zero_atom(&[2.0; 10], 50).unwrap();
        assert_eq!(d.zero_fraction, 0.0);
        assert!(d.density.iter().all(|f| f.is_finite()));
    }

    #[test]
    fn t_quantiles_match_the_textbook_values() {
        // Two-sided 95 % critical values.
        for (df, t) in [
            (1.0, 12.7062),
            (2.0, 4.3027),
            (4.0, 2.7764),
            (10.0, 2.2281),
            (30.0, 2.0423),
        ] {
            let q = student_t_quantile(0.975, df);
            assert!((q - t).abs() < 1e-3, "df {df}: {q} vs {t}");
        }
        // Large df → normal 1.95996.
        assert!((student_t_quantile(0.975, 1e6) - 1.959_96).abs() < 1e-4);
        assert!((student_t_cdf(0.0, 5.0) - 0.5).abs() < 1e-14);
    }

    #[test]
    fn ln_gamma_of_integers_is_log_factorial() {
        assert!(ln_gamma(1.0).abs() < 1e-13);
        assert!((ln_gamma(6.0) - 120f64.ln()).abs() < 1e-12);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-12);
    }

    #[test]
    fn summary_and_interval_of_a_known_sample() {
        let x = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        let s = Summary::of(&x).unwrap();
        assert_eq!(s.mean, 5.0);
        assert!((s.std - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!((s.min, s.median, s.max), (2.0, 4.5, 9.0));
        let ci = MeanInterval::t_interval(&x, 0.95).unwrap();
        let expect = 2.364_624 * s.std / 8f64.sqrt();
        assert!((ci.half_width - expect).abs() < 1e-4, "{}", ci.half_width);
        assert!(MeanInterval::t_interval(&[1.0], 0.95)
            .unwrap()
            .half_width
            .is_nan());
    }

    #[test]
    fn kde_integrates_to_one() {
        let x: Vec<f64> = (0..200).map(|i| ((i * 37) % 101) as f64 / 10.0).collect();
        let (p, d) = kde(&x, 400);
        let dx = p[1] - p[0];
        let integral: f64 = d.iter().sum::<f64>() * dx;
        assert!((integral - 1.0).abs() < 1e-3, "{integral}");
        let (p, d) = kde(&[3.0; 5], 50);
        assert!(d.iter().all(|v| v.is_finite()) && p.len() == 50);
    }
}
