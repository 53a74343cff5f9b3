//! The allowed range of every user-settable parameter, in one place, so
//! that the scene file, the command line and the dynamics code accept and
//! reject the same values and every rejection names the key and the range.
//!
//! The bounds are what the model and the machine can carry, not what the
//! paper used: the lower bounds keep the run finite (a disc velocity of
//! 1e-9 m/s would take 5e8 s of simulated time), the upper bounds keep the
//! work and memory of one run bounded (a disc velocity of 1e8 m/s makes the
//! integrator resolve contact dynamics on a nanosecond run; 1e8 particles
//! do not fit in memory).

use std::fmt;

/// A closed or half-open interval of allowed values for one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// The parameter's name as users write it (scene key or field name).
    pub key: &'static str,
    /// Lower bound.
    pub lo: f64,
    /// Whether `lo` itself is allowed.
    pub lo_inclusive: bool,
    /// Upper bound.
    pub hi: f64,
    /// Whether `hi` itself is allowed.
    pub hi_inclusive: bool,
    /// Unit symbol for messages ("" for dimensionless).
    pub unit: &'static str,
}

/// A value outside its [`Range`] (or NaN/infinite).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value} is outside the allowed range {range}")]
pub struct RangeError {
    /// The parameter.
    pub key: String,
    /// The offending value as written.
    pub value: String,
    /// The allowed range, e.g. "[0.001, 5] m/s".
    pub range: String,
}

impl Range {
    /// Whether `v` is finite and inside the range.
    pub fn contains(&self, v: f64) -> bool {
        v.is_finite()
            && (if self.lo_inclusive {
                v >= self.lo
            } else {
                v > self.lo
            })
            && (if self.hi_inclusive {
                v <= self.hi
            } else {
                v < self.hi
            })
    }

    /// `Ok` if `v` is inside; otherwise the error names `key` (which may be
    /// a longer dotted scene key than [`Range::key`]) and the range.
    pub fn check_as(&self, key: &str, v: f64) -> Result<(), RangeError> {
        if self.contains(v) {
            Ok(())
        } else {
            Err(RangeError {
                key: key.to_owned(),
                value: fmt_value(v),
                range: self.to_string(),
            })
        }
    }

    /// [`Range::check_as`] under the range's own key.
    pub fn check(&self, v: f64) -> Result<(), RangeError> {
        self.check_as(self.key, v)
    }

    /// Checks a count (integers are carried exactly up to 2^53).
    pub fn check_count_as(&self, key: &str, n: usize) -> Result<(), RangeError> {
        self.check_as(key, n as f64).map_err(|mut e| {
            e.value = n.to_string();
            e
        })
    }
}

fn fmt_value(v: f64) -> String {
    if v != 0.0 && (v.abs() >= 1e6 || v.abs() < 1e-3) && v.is_finite() {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let open = if self.lo_inclusive { '[' } else { '(' };
        let close = if self.hi_inclusive { ']' } else { ')' };
        write!(
            f,
            "{open}{}, {}{close}",
            fmt_value(self.lo),
            fmt_value(self.hi)
        )?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

const fn closed(key: &'static str, lo: f64, hi: f64, unit: &'static str) -> Range {
    Range {
        key,
        lo,
        lo_inclusive: true,
        hi,
        hi_inclusive: true,
        unit,
    }
}

/// Allowed grain sizes (equivalent-volume diameter), m: 0.1 µm to 50 mm.
pub const GRAIN_SIZE_M: Range = Range {
    key: "d50_m",
    lo: 1e-7,
    lo_inclusive: true,
    hi: 0.05,
    hi_inclusive: true,
    unit: "m",
};

/// Allowed σ of ln d (log-normal and grit distributions): > 0, ≤ 2.
pub const SIZE_SIGMA: Range = Range {
    key: "sigma",
    lo: 0.0,
    lo_inclusive: false,
    hi: 2.0,
    hi_inclusive: true,
    unit: "",
};

/// Number of particles n_p.
pub const N_PARTICLES: Range = closed("n_particles", 1.0, 10_000.0, "");
/// Disc velocity under the specimen centre v_T.
pub const V_T_M_PER_S: Range = closed("v_t_m_per_s", 1e-3, 5.0, "m/s");
/// Dead-weight load F_g (up to 10⁶ N: test 1's 10 N per particle on the
/// largest n_p of [`N_PARTICLES`] is 10⁵ N).
pub const F_G_N: Range = closed("f_g_n", 0.1, 1e6, "N");
/// Force every FE job aims at, N (`fe-prepare --force-target`).
pub const FE_FORCE_TARGET_N: Range = closed("force_target", 1.0, 1e5, "N");
/// Disc travel under the specimen centre.
pub const TRAVEL_M: Range = closed("travel_m", 1e-4, 100.0, "m");
/// Integrator relative tolerance.
pub const RTOL: Range = Range {
    key: "rtol",
    lo: 1e-13,
    lo_inclusive: false,
    hi: 0.1,
    hi_inclusive: false,
    unit: "",
};
/// Chamfer angle.
pub const CHAMFER_ANGLE_DEG: Range = Range {
    key: "chamfer_angle_deg",
    lo: 0.0,
    lo_inclusive: true,
    hi: 89.0,
    hi_inclusive: false,
    unit: "°",
};
/// Initial gap height h0(0).
pub const H0_INITIAL_M: Range = closed("h0_initial_m", 1e-6, 0.1, "m");
/// Coordinates of the disc axis.
pub const DISC_CENTRE_M: Range = closed("disc_centre_m", -10.0, 10.0, "m");
/// Gravitational acceleration.
pub const GRAVITY_M_PER_S2: Range = closed("gravity_m_per_s2", 1e-3, 1e3, "m/s²");
/// Output samples over the run: at least this many are needed for the
/// statistics (mean, percentiles) to mean something.
pub const MIN_OUTPUT_SAMPLES: usize = 10;
/// Output samples over the run: the upper bound (memory of the time series).
pub const MAX_OUTPUT_SAMPLES: usize = 20_000_000;
/// Recorded particle-history samples (n_p × history times) one run may
/// hold in memory.
pub const MAX_HISTORY_SAMPLES: usize = 50_000_000;
/// Sample directions of the critical-point search (`tribo particle --samples`).
pub const SUPPORT_SAMPLES: Range = closed("samples", 100.0, 1e7, "");
/// Persistence threshold of the support-orientation simplification as a
/// percentage of the largest particle height (`--persistence 0.1%`).
pub const PERSISTENCE_PERCENT: Range = closed("persistence", 0.0, 50.0, "%");
/// Persistence threshold in metres (`--persistence 5um`).
pub const PERSISTENCE_M: Range = closed("persistence", 0.0, 0.01, "m");
/// Orientation budget: antipodal pairs of critical points (`--max-pairs`);
/// 3 is the least any particle has (one max, min and saddle pair).
pub const MAX_PAIRS: Range = closed("max_pairs", 3.0, 10_000.0, "");
/// Log-spaced points of the library's force grid (`tribo fe-run --grid-points`).
pub const GRID_POINTS: Range = closed("grid_points", 2.0, 10_000.0, "");
/// Metres per file unit of a particle mesh (`--units`/`--scale`).
pub const SCALE_M_PER_UNIT: Range = Range {
    key: "scale",
    lo: 0.0,
    lo_inclusive: false,
    hi: 1e3,
    hi_inclusive: true,
    unit: "m per file unit",
};
/// Sanity flag threshold: the share of loaded particle-force evaluations
/// beyond the library's last force point above which a run is flagged
/// (`[sanity] max_extrapolated_fraction`). Beyond the last point the curve
/// is extended along its last segment, which no FE job backs.
pub const MAX_EXTRAPOLATED_FRACTION: Range = closed("max_extrapolated_fraction", 0.0, 1.0, "");
/// Default of [`MAX_EXTRAPOLATED_FRACTION`]: 1 %.
pub const DEFAULT_MAX_EXTRAPOLATED_FRACTION: f64 = 0.01;
/// Sanity flag threshold: the share of the specimen footprint area outside
/// the particle sector above which a run is flagged
/// (`[sanity] max_uncovered_footprint_fraction`).
pub const MAX_UNCOVERED_FOOTPRINT_FRACTION: Range =
    closed("max_uncovered_footprint_fraction", 0.0, 1.0, "");
/// Default of [`MAX_UNCOVERED_FOOTPRINT_FRACTION`]: 1 %.
pub const DEFAULT_MAX_UNCOVERED_FOOTPRINT_FRACTION: f64 = 0.01;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_and_bounds() {
        assert!(RTOL.check(f64::NAN).is_err());
        assert!(RTOL.check(0.1).is_err());
        assert!(RTOL.check(1e-5).is_ok());
        assert!(V_T_M_PER_S.check(5.0).is_ok());
        let e = V_T_M_PER_S.check(1e8).unwrap_err().to_string();
        assert_eq!(
            e,
            "v_t_m_per_s = 1e8 is outside the allowed range [0.001, 5] m/s"
        );
        let e = N_PARTICLES
            .check_count_as("operating.n_particles", 100_000_000)
            .unwrap_err();
        assert_eq!(e.value, "100000000");
    }
}
