//! Grain size distributions (docs/model.md §5.2). The size parameter of a
//! grain is its equivalent-volume diameter `d = (6V/π)^{1/3}`; a grain of
//! size d is the library's particle (size d_ref) scaled by `s = d / d_ref`,
//! and one curve library serves every size by similarity
//! ([`crate::curves::eval::ScaledTable`]).
//!
//! Distributions ([`SizeDistribution`]), all by number of grains:
//! * `Single`: every grain at the library's size (s = 1, nothing drawn);
//! * `LogNormal`: ln d normal with median ln d50 and standard deviation σ;
//! * `Table`: a cumulative distribution (a sieve analysis): sizes
//!   d_0 < … < d_m and the fraction F_i of grains smaller than d_i,
//!   F_0 = 0, F_m = 1, non-decreasing; between the points the inverse is
//!   linear in ln d (sieve series are geometric);
//! * a named FEPA F-grit ([`fepa_grit`]): log-normal about the grit's
//!   d50 with a user-chosen σ.
//!
//! Draws take uniform numbers from the particle's own random stream, so a
//! run stays deterministic per seed.

use crate::ranges::{RangeError, GRAIN_SIZE_M, SIZE_SIGMA};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// σ of ln d assumed for a named grit when the scene gives none. FEPA
/// 42-2 bounds a microgrit by d_s3 (coarse end) and d_s94 (fine end) at
/// roughly 1.5–2.5 × and 0.4–0.6 × its d_s50, i.e. σ ≈ 0.2–0.5; 0.25 is a
/// narrow, well-classified grit.
pub const DEFAULT_GRIT_SIGMA: f64 = 0.25;

/// Largest number of log-normal σ a draw may lie from the median: draws
/// beyond ±4σ (probability 6e-5) are clamped there, so that no grain falls
/// outside [`GRAIN_SIZE_M`] by a tail event.
pub const LOGNORMAL_CLAMP_SIGMA: f64 = 4.0;

/// One FEPA F-grit: its name and median size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FepaGrit {
    /// Name as in the standard (`F4` … `F2000`).
    pub name: &'static str,
    /// Median grain size d50, m.
    pub d50_m: f64,
    /// Microgrit (FEPA 42-2, sedimentation) or macrogrit (FEPA 42-1, sieving).
    pub micro: bool,
}

const fn macro_grit(name: &'static str, d50_um: f64) -> FepaGrit {
    FepaGrit {
        name,
        d50_m: d50_um * 1e-6,
        micro: false,
    }
}

const fn micro_grit(name: &'static str, d50_um: f64) -> FepaGrit {
    FepaGrit {
        name,
        d50_m: d50_um * 1e-6,
        micro: true,
    }
}

/// The FEPA F-grits for bonded abrasives and their median sizes.
///
/// Source: FEPA Standard 42-1:2006 (macrogrits F4–F220, graded by test
/// sieves; the values are the nominal mean grain sizes of the sieve
/// classes) and FEPA Standard 42-2:2006 (microgrits F230–F2000, the
/// median d_s50 measured with the sedimentation tube); cited in
/// docs/model.md §5.2.
pub const FEPA_F_GRITS: &[FepaGrit] = &[
    macro_grit("F4", 4890.0),
    macro_grit("F5", 4125.0),
    macro_grit("F6", 3460.0),
    macro_grit("F7", 2900.0),
    macro_grit("F8", 2460.0),
    macro_grit("F10", 2085.0),
    macro_grit("F12", 1765.0),
    macro_grit("F14", 1470.0),
    macro_grit("F16", 1230.0),
    macro_grit("F20", 1040.0),
    macro_grit("F22", 885.0),
    macro_grit("F24", 745.0),
    macro_grit("F30", 625.0),
    macro_grit("F36", 525.0),
    macro_grit("F40", 438.0),
    macro_grit("F46", 370.0),
    macro_grit("F54", 310.0),
    macro_grit("F60", 260.0),
    macro_grit("F70", 218.0),
    macro_grit("F80", 185.0),
    macro_grit("F90", 154.0),
    macro_grit("F100", 129.0),
    macro_grit("F120", 109.0),
    macro_grit("F150", 82.0),
    macro_grit("F180", 69.0),
    macro_grit("F220", 58.0),
    micro_grit("F230", 53.0),
    micro_grit("F240", 44.5),
    micro_grit("F280", 36.5),
    micro_grit("F320", 29.2),
    micro_grit("F360", 22.8),
    micro_grit("F400", 17.3),
    micro_grit("F500", 12.8),
    micro_grit("F600", 9.3),
    micro_grit("F800", 6.5),
    micro_grit("F1000", 4.5),
    micro_grit("F1200", 3.0),
    micro_grit("F1500", 2.0),
    micro_grit("F2000", 1.2),
];

/// The FEPA F-grit called `name` (case-insensitive, `F400` or `f400`).
pub fn fepa_grit(name: &str) -> Option<&'static FepaGrit> {
    FEPA_F_GRITS
        .iter()
        .find(|g| g.name.eq_ignore_ascii_case(name.trim()))
}

/// Why a size distribution cannot be used; names the scene key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SizeError {
    /// A value outside its range.
    #[error(transparent)]
    Range(#[from] RangeError),
    /// A malformed table or unknown name.
    #[error("{key}: {reason}")]
    Invalid {
        /// The scene key.
        key: String,
        /// What is wrong and what to do.
        reason: String,
    },
}

/// A grain size distribution by number (module docs).
#[derive(Debug, Clone, PartialEq)]
pub enum SizeDistribution {
    /// Every grain at the library's size (s = 1).
    Single,
    /// ln d ~ N(ln d50, σ²), draws clamped at ±[`LOGNORMAL_CLAMP_SIGMA`]·σ.
    LogNormal {
        /// Median size, m.
        d50_m: f64,
        /// Standard deviation of ln d.
        sigma: f64,
    },
    /// A cumulative number distribution (sieve analysis).
    Table {
        /// Sizes, m, strictly increasing.
        sizes_m: Vec<f64>,
        /// Fraction of grains smaller than each size: 0 first, 1 last,
        /// non-decreasing.
        cumulative: Vec<f64>,
    },
}

impl SizeDistribution {
    /// A named FEPA F-grit as a log-normal distribution with `sigma`;
    /// `key` is the scene key for the error (unknown grit names are listed).
    pub fn grit(name: &str, sigma: f64, key: &str) -> Result<Self, SizeError> {
        let g = fepa_grit(name).ok_or_else(|| SizeError::Invalid {
            key: key.to_owned(),
            reason: format!(
                "unknown FEPA F-grit {name:?}; known: {}",
                FEPA_F_GRITS
                    .iter()
                    .map(|g| g.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        })?;
        Ok(SizeDistribution::LogNormal {
            d50_m: g.d50_m,
            sigma,
        })
    }

    /// Checks every value; `prefix` is the scene table (e.g.
    /// `particle.size`) for the key names in errors.
    pub fn validate(&self, prefix: &str) -> Result<(), SizeError> {
        match self {
            SizeDistribution::Single => Ok(()),
            SizeDistribution::LogNormal { d50_m, sigma } => {
                GRAIN_SIZE_M.check_as(&format!("{prefix}.d50_m"), *d50_m)?;
                SIZE_SIGMA.check_as(&format!("{prefix}.sigma"), *sigma)?;
                Ok(())
            }
            SizeDistribution::Table {
                sizes_m,
                cumulative,
            } => {
                let bad = |key: &str, reason: String| SizeError::Invalid {
                    key: format!("{prefix}.{key}"),
                    reason,
                };
                if sizes_m.len() < 2 || sizes_m.len() != cumulative.len() {
                    return Err(bad(
                        "sizes_m",
                        format!(
                            "needs at least 2 sizes and as many cumulative fractions ({} sizes, {} fractions)",
                            sizes_m.len(),
                            cumulative.len()
                        ),
                    ));
                }
                for (i, d) in sizes_m.iter().enumerate() {
                    GRAIN_SIZE_M.check_as(&format!("{prefix}.sizes_m[{i}]"), *d)?;
                }
                if let Some(i) = sizes_m
                    .windows(2)
                    .position(|w| w[1] <= w[0] || w[1].is_nan())
                {
                    return Err(bad(
                        "sizes_m",
                        format!(
                            "sizes must increase strictly: sizes_m[{}] = {} ≥ sizes_m[{}] = {}",
                            i,
                            sizes_m[i],
                            i + 1,
                            sizes_m[i + 1]
                        ),
                    ));
                }
                if let Some(i) = cumulative
                    .iter()
                    .position(|c| !(c.is_finite() && (0.0..=1.0).contains(c)))
                {
                    return Err(bad(
                        "cumulative",
                        format!("cumulative[{i}] = {} is not in [0, 1]", cumulative[i]),
                    ));
                }
                if let Some(i) = cumulative.windows(2).position(|w| w[1] < w[0]) {
                    return Err(bad(
                        "cumulative",
                        format!(
                            "cumulative fractions must not decrease: cumulative[{}] = {} > cumulative[{}] = {}",
                            i, cumulative[i], i + 1, cumulative[i + 1]
                        ),
                    ));
                }
                let (first, last) = (cumulative[0], cumulative[cumulative.len() - 1]);
                if first != 0.0 || (last - 1.0).abs() > 1e-9 {
                    return Err(bad(
                        "cumulative",
                        format!(
                            "the fractions must run from 0 (no grain below the first size) to 1 (every grain below the last), got {first} … {last}; give the fraction passing each sieve, normalised"
                        ),
                    ));
                }
                Ok(())
            }
        }
    }

    /// Whether every grain has the library's size (nothing is drawn).
    pub fn is_single(&self) -> bool {
        matches!(self, SizeDistribution::Single)
    }

    /// The short name used in summaries.
    pub fn name(&self) -> &'static str {
        match self {
            SizeDistribution::Single => "single",
            SizeDistribution::LogNormal { .. } => "lognormal",
            SizeDistribution::Table { .. } => "table",
        }
    }

    /// Median size, m (`None` for `Single`: the library's size).
    pub fn median_m(&self) -> Option<f64> {
        match self {
            SizeDistribution::Single => None,
            SizeDistribution::LogNormal { d50_m, .. } => Some(*d50_m),
            SizeDistribution::Table { .. } => Some(self.table_quantile_m(0.5)),
        }
    }

    /// Inverse of the table's cumulative distribution at `p` ∈ [0, 1],
    /// linear in ln d between the points; flat steps (a class with no
    /// grains) are skipped.
    fn table_quantile_m(&self, p: f64) -> f64 {
        let SizeDistribution::Table {
            sizes_m,
            cumulative,
        } = self
        else {
            unreachable!("table_quantile_m of a non-table distribution")
        };
        let p = p.clamp(0.0, 1.0);
        // First segment i with cumulative[i] ≤ p ≤ cumulative[i+1], cum rising.
        let n = sizes_m.len();
        for i in 0..n - 1 {
            let (c0, c1) = (cumulative[i], cumulative[i + 1]);
            if c1 > c0 && p <= c1 {
                let t = ((p - c0) / (c1 - c0)).clamp(0.0, 1.0);
                let (l0, l1) = (sizes_m[i].ln(), sizes_m[i + 1].ln());
                return (l0 + t * (l1 - l0)).exp();
            }
        }
        sizes_m[n - 1]
    }

    /// Draws one grain size, m, from `rng` (`None` for `Single`: nothing is
    /// drawn, the stream is untouched). Log-normal by Box–Muller (two
    /// uniforms), table by inversion (one uniform).
    pub fn sample_m(&self, rng: &mut ChaCha8Rng) -> Option<f64> {
        match self {
            SizeDistribution::Single => None,
            SizeDistribution::LogNormal { d50_m, sigma } => {
                let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
                let u2: f64 = rng.random();
                let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                let z = z.clamp(-LOGNORMAL_CLAMP_SIGMA, LOGNORMAL_CLAMP_SIGMA);
                Some(d50_m * (sigma * z).exp())
            }
            SizeDistribution::Table { .. } => Some(self.table_quantile_m(rng.random())),
        }
    }
}

/// Equivalent-volume diameter `(6V/π)^{1/3}` of a body of volume `volume_m3`, m.
pub fn equivalent_volume_diameter_m(volume_m3: f64) -> f64 {
    (6.0 * volume_m3 / std::f64::consts::PI).cbrt()
}

/// Running statistics of drawn sizes (count, mean, min, max, and the
/// geometric mean and σ of ln d) for summaries.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SizeStats {
    /// Number of grains drawn (initial draws and re-entries).
    pub n: u64,
    /// Arithmetic mean size, m.
    pub mean_m: f64,
    /// Smallest size, m.
    pub min_m: f64,
    /// Largest size, m.
    pub max_m: f64,
    /// exp(mean of ln d), m (the median of a log-normal).
    pub geometric_mean_m: f64,
    /// Standard deviation of ln d.
    pub sigma_ln: f64,
}

impl SizeStats {
    /// Statistics of `sizes_m` (all > 0); the default (n = 0) when empty.
    pub fn of(sizes_m: &[f64]) -> Self {
        if sizes_m.is_empty() {
            return SizeStats::default();
        }
        let n = sizes_m.len() as f64;
        let mean = sizes_m.iter().sum::<f64>() / n;
        let lmean = sizes_m.iter().map(|d| d.ln()).sum::<f64>() / n;
        let lvar = sizes_m
            .iter()
            .map(|d| (d.ln() - lmean).powi(2))
            .sum::<f64>()
            / (n - 1.0).max(1.0);
        SizeStats {
            n: sizes_m.len() as u64,
            mean_m: mean,
            min_m: sizes_m.iter().cloned().fold(f64::INFINITY, f64::min),
            max_m: sizes_m.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            geometric_mean_m: lmean.exp(),
            sigma_ln: lvar.sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn lognormal_draws_have_the_median_and_sigma() {
        let d = SizeDistribution::LogNormal {
            d50_m: 17.3e-6,
            sigma: 0.3,
        };
        d.validate("particle.size").unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let v: Vec<f64> = (0..20_000).map(|_| d.sample_m(&mut rng).unwrap()).collect();
        let s = SizeStats::of(&v);
        // Standard error of the mean of ln d: σ/√n = 0.002.
        assert!((s.geometric_mean_m / 17.3e-6 - 1.0).abs() < 0.01, "{s:?}");
        assert!((s.sigma_ln / 0.3 - 1.0).abs() < 0.03, "{s:?}");
        // Mean of a log-normal: d50·exp(σ²/2).
        assert!((s.mean_m / (17.3e-6 * (0.045f64).exp()) - 1.0).abs() < 0.01);
    }

    #[test]
    fn table_inverse_reproduces_the_cumulative_fractions() {
        let d = SizeDistribution::Table {
            sizes_m: vec![10e-6, 20e-6, 40e-6, 80e-6],
            cumulative: vec![0.0, 0.2, 0.2, 1.0],
        };
        d.validate("particle.size").unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let v: Vec<f64> = (0..20_000).map(|_| d.sample_m(&mut rng).unwrap()).collect();
        let below = |x: f64| v.iter().filter(|&&d| d < x).count() as f64 / v.len() as f64;
        // Binomial standard error at n = 20 000: ≤ 0.0036.
        assert!((below(20e-6) - 0.2).abs() < 0.015);
        assert!((below(40e-6) - 0.2).abs() < 0.015); // empty class
        assert!(v.iter().all(|&x| (10e-6..=80e-6).contains(&x)));
        // Linear in ln d within a class: the class midpoint in ln d holds half.
        let mid = (40e-6f64 * 80e-6).sqrt();
        assert!((below(mid) - 0.6).abs() < 0.015);
        assert!(
            (d.median_m().unwrap() / (40e-6 * (80e-6f64 / 40e-6).powf(0.375)) - 1.0).abs() < 1e-12
        );
    }

    #[test]
    fn bad_distributions_name_the_key() {
        let e = SizeDistribution::LogNormal {
            d50_m: -1e-6,
            sigma: 0.2,
        }
        .validate("particle.size")
        .unwrap_err();
        assert!(e.to_string().contains("particle.size.d50_m"), "{e}");
        let e = SizeDistribution::LogNormal {
            d50_m: 1e-5,
            sigma: 0.0,
        }
        .validate("particle.size")
        .unwrap_err();
        assert!(e.to_string().contains("particle.size.sigma"), "{e}");
        let e = SizeDistribution::Table {
            sizes_m: vec![1e-5, 2e-5],
            cumulative: vec![0.0, 0.9],
        }
        .validate("particles[1].size")
        .unwrap_err();
        assert!(
            e.to_string().contains("particles[1].size.cumulative"),
            "{e}"
        );
        let e = SizeDistribution::grit("F401", 0.2, "particle.size.grit").unwrap_err();
        assert!(e.to_string().contains("particle.size.grit") && e.to_string().contains("F400"));
        assert_eq!(fepa_grit("f400").unwrap().d50_m, 17.3e-6);
    }

    #[test]
    fn fepa_table_is_ordered_coarse_to_fine() {
        assert!(FEPA_F_GRITS.windows(2).all(|w| w[1].d50_m < w[0].d50_m));
        assert_eq!(FEPA_F_GRITS.iter().filter(|g| g.micro).count(), 13);
        assert_eq!(FEPA_F_GRITS.first().unwrap().name, "F4");
        assert_eq!(FEPA_F_GRITS.last().unwrap().name, "F2000");
    }

    #[test]
    fn equivalent_diameter_of_a_sphere_is_its_diameter() {
        let r: f64 = 1.5e-3;
        let v = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        assert!((equivalent_volume_diameter_m(v) - 2.0 * r).abs() < 1e-15);
    }
}
