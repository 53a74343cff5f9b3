//! Curve evaluation for a query orientation (docs/model.md §1.4, §5.1): the
//! interpolated force–gap-height curve h*(F), its inverse `F_load(h)` (0
//! where `h ≥ h*(0)`) and the steel indentation `Δz2*(F)`.
//!
//! Two interpolation modes ([`InterpolationMode`]):
//! * `paper` (§1.4): `h*(F) = Σ g_i·h_i(F)`; the zero-force height h*(0) is
//!   only as good as the support set;
//! * `exact_height` (§5.1): `h*(F) = h_p(r) − Σ g_i·(Δz1_i + Δz2_i)(F)`, with
//!   h_p(r) the exact height of the posed hull (hill climbing on the hull's
//!   vertex graph from the support vertices of the nearest support
//!   orientation) and the approach `Δz1_i + Δz2_i = h_i(0) − h_i(F)` (Eq. 1
//!   with Δz(0) = 0). Only the deformation is interpolated, so h*(0) = h_p(r)
//!   and the force is still continuous at contact onset.
//!
//! In both modes `Δz2*(F) = Σ g_i·Δz2_i(F)` and both are evaluated as
//! `h*(F_j) = base + Σ g_i·s_i(F_j)` on the grid: base = 0 and s_i = h_i
//! (paper), base = h_p(r) and s_i = h_i − h_i(0) (exact height), so the hot
//! path is one code path without branches on the mode.
//!
//! Two tiers (the hot path allocates nothing):
//! * [`CurveTable`]: built once from a [`CurveLibrary`]; owns the spherical
//!   triangulation of the support vectors, the tables and (exact-height
//!   mode) the particle's hull; gives the [`Interpolant`] of a query
//!   orientation ([`CurveTable::interpolant`], with a per-particle facet
//!   hint).
//! * [`InterpolatedCurve`]: a borrowed view of three curves, their weights
//!   and the base height. `h*` is evaluated lazily at the grid points that a
//!   binary search touches (three loads per point), so nothing is copied.
//!
//! Grain size by similarity (docs/model.md §5.2): an [`Interpolant`] carries
//! a length scale s (1 = the library's particle). Elasticity and
//! rate-independent plasticity have no length scale, so the grain scaled by
//! s has `h_s(F) = s·h₁(F/s²)`, `Δz2_s(F) = s·Δz2₁(F/s²)` and
//! `F_load,s(h) = s²·F_load,1(h/s)` ([`similarity_scaling_eq52`]); in
//! exact-height mode the hull height scales with the grain (s·h_p(r)).
//! [`ScaledTable`] is a table seen at one scale. At s = 1 every operation
//! is a multiplication or division by 1, so results are bit-identical to
//! the unscaled evaluation.
//!
//! Between grid points every curve is linear in F (and so is h*, hence its
//! inverse is linear in h). Beyond the last grid point the curve is extended
//! along its last segment; every such evaluation is flagged
//! ([`ForceAtGap::extrapolated`], [`DepthAtForce::extrapolated`]) so that
//! the caller counts it — it is never silent.

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::{CurveError, CurveLibrary};
use crate::orient::SphericalTriangulation;
use crate::particle::convex::ConvexSupport;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Weights of one query orientation: `(library orientation index, g_i)`,
/// g_i ≥ 0, Σ g_i = 1 (docs/model.md §1.4).
pub type Weights = [(usize, f64); 3];

/// Largest relative difference allowed between a library's `h_p_m` at a
/// support orientation and the hull height of the particle given for the
/// exact-height mode: a larger one means the library belongs to another
/// particle (or another scale of it). 0.1 % admits the facet sag of a
/// tessellated sphere given an isotropic library of height 2R.
pub const HULL_MATCH_REL_TOL: f64 = 1e-3;

/// How h*(F) is built from the support curves (docs/model.md §1.4, §5.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InterpolationMode {
    /// The paper's: `h*(F) = Σ g_i·h_i(F)` (§1.4).
    Paper,
    /// `h*(F) = h_p(r) − Σ g_i·(Δz1_i + Δz2_i)(F)` (§5.1): the exact height
    /// of the posed hull, only the deformation interpolated.
    ExactHeight,
}

impl InterpolationMode {
    /// Both modes, paper first.
    pub const ALL: [InterpolationMode; 2] =
        [InterpolationMode::Paper, InterpolationMode::ExactHeight];

    /// The name used in scene files and summaries (`paper`, `exact_height`).
    pub fn as_str(self) -> &'static str {
        match self {
            InterpolationMode::Paper => "paper",
            InterpolationMode::ExactHeight => "exact_height",
        }
    }
}

impl std::fmt::Display for InterpolationMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for InterpolationMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(InterpolationMode::Paper),
            "exact_height" => Ok(InterpolationMode::ExactHeight),
            other => Err(format!(
                "unknown interpolation mode {other:?}: use \"paper\" (docs/model.md §1.4) or \"exact_height\" (docs/model.md §5.1)"
            )),
        }
    }
}

/// The particle's hull for the exact-height mode, with the support
/// vertices (bottom, top) of every support orientation as hill-climbing
/// starts.
#[derive(Debug, Clone)]
struct ExactHull {
    hull: ConvexSupport,
    hints: Vec<[usize; 2]>,
}

/// The curve library in evaluation form.
#[derive(Debug, Clone)]
pub struct CurveTable {
    /// Common force grid, N (starts at 0, strictly increasing).
    force_grid_n: Vec<f64>,
    /// `shape_m[i][j]`: s_i(F_j) of the module docs (h_i or h_i − h_i(0)), m.
    shape_m: Vec<Vec<f64>>,
    /// `dz2_m[i][j]`: steel indentation depth, m.
    dz2_m: Vec<Vec<f64>>,
    /// `shape_m[i][0]` for each orientation, m.
    shape0_m: Vec<f64>,
    /// `h_m[i][0]` (the library's zero-force height) for each orientation, m.
    h0_m: Vec<f64>,
    /// Unit support vectors (body frame).
    r_body: Vec<Vector3<f64>>,
    /// Triangulation of the support vectors.
    triangulation: SphericalTriangulation,
    /// The hull (exact-height mode only).
    exact: Option<ExactHull>,
}

/// What one query orientation needs for evaluation: its weights, the
/// base height of the module docs (0 in paper mode, h_p(r) in exact-height
/// mode) and the grain's length scale. Plain data (`Copy`), so a particle
/// can keep it while its orientation does not change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interpolant {
    /// Weights g_i.
    pub w: Weights,
    /// Base height at the library's scale (s = 1), m.
    pub base_m: f64,
    /// Length scale s of the grain against the library's particle
    /// (docs/model.md §5.2; 1 = the library's particle, > 0).
    pub scale: f64,
}

/// The similarity law of docs/model.md §5.2 for a grain scaled by `scale`
/// (s): the library-scale force `F₁ = F/s²` that corresponds to force
/// `force_n` of the scaled grain, and the factor s that turns a
/// library-scale length (h, Δz) into the scaled grain's. So
/// `h_s(F) = s·h₁(F/s²)` and `F_s(δ) = s²·F₁(δ/s)`.
#[inline]
pub fn similarity_scaling_eq52(force_n: f64, scale: f64) -> (f64, f64) {
    (force_n / (scale * scale), scale)
}
/// Force of an interpolated curve at a gap height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceAtGap {
    /// `F_load(h)`, N (0 when `h ≥ h*(0)`).
    pub force_n: f64,
    /// `dF_load/dh`, N/m (≤ 0; 0 when unloaded).
    pub dforce_dgap_n_per_m: f64,
    /// The gap was below the curve's last grid point: the value comes from
    /// the extension of the last segment.
    pub extrapolated: bool,
}

/// Indentation depth of an interpolated curve at a force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthAtForce {
    /// Δz2*(F), m.
    pub dz2_m: f64,
    /// The force exceeded the last grid point (extension of the last segment).
    pub extrapolated: bool,
}

impl CurveTable {
    /// Validates `lib` and triangulates its support vectors; paper mode.
    ///
    /// Errors: an invalid library, or support vectors that cannot be
    /// triangulated (fewer than 4, duplicates, hemispherical), as
    /// [`CurveError::Invalid`] naming `origin`.
    pub fn new(lib: &CurveLibrary, origin: &str) -> Result<Self, CurveError> {
        lib.validate(origin)?;
        let r: Vec<Vector3<f64>> = lib
            .orientations
            .iter()
            .map(|o| Vector3::from(o.r_body).normalize())
            .collect();
        let triangulation = SphericalTriangulation::new(&r).map_err(|e| CurveError::Invalid {
            origin: origin.to_owned(),
            reason: format!("support vectors cannot be triangulated: {e}"),
        })?;
        let h_m: Vec<Vec<f64>> = lib.orientations.iter().map(|o| o.h_m.clone()).collect();
        Ok(CurveTable {
            force_grid_n: lib.force_grid_n.clone(),
            shape0_m: h_m.iter().map(|h| h[0]).collect(),
            h0_m: h_m.iter().map(|h| h[0]).collect(),
            shape_m: h_m,
            dz2_m: lib.orientations.iter().map(|o| o.dz2_m.clone()).collect(),
            r_body: r,
            triangulation,
            exact: None,
        })
    }

    /// The table of `lib` in exact-height mode (docs/model.md §5.1) for the particle
    /// whose convex hull is `hull` (body frame, the frame of the library's
    /// `r_body`).
    ///
    /// Errors: as [`CurveTable::new`], and [`CurveError::HullMismatch`] when
    /// the hull's height at a support orientation differs from the library's
    /// `h_p_m` by more than [`HULL_MATCH_REL_TOL`] (the library belongs to
    /// another particle).
    pub fn exact_height(
        lib: &CurveLibrary,
        origin: &str,
        hull: ConvexSupport,
    ) -> Result<Self, CurveError> {
        let mut t = Self::new(lib, origin)?;
        let mut hints = Vec::with_capacity(t.r_body.len());
        for (i, (r, o)) in t.r_body.iter().zip(&lib.orientations).enumerate() {
            let mut h = [0usize; 2];
            let (lo, hi) = hull.extent(r, &mut h);
            let (blo, bhi) = hull.extent_brute(r);
            debug_assert!(lo == blo && hi == bhi, "hill climb missed the support");
            let h_hull = bhi - blo;
            if !((h_hull - o.h_p_m).abs() <= HULL_MATCH_REL_TOL * o.h_p_m) {
                return Err(CurveError::HullMismatch {
                    origin: origin.to_owned(),
                    orientation: i,
                    library_h_p_m: o.h_p_m,
                    hull_h_p_m: h_hull,
                });
            }
            hints.push(h);
        }
        for s in t.shape_m.iter_mut() {
            let h0 = s[0];
            for x in s.iter_mut() {
                *x -= h0;
            }
        }
        t.shape0_m = vec![0.0; t.shape_m.len()];
        t.exact = Some(ExactHull { hull, hints });
        Ok(t)
    }

    /// The table of `lib` in `mode`; `hull` is needed (and only used) for
    /// [`InterpolationMode::ExactHeight`].
    ///
    /// Errors: as [`CurveTable::exact_height`], and [`CurveError::Invalid`]
    /// when the exact-height mode is asked for without a hull.
    pub fn with_mode(
        lib: &CurveLibrary,
        origin: &str,
        mode: InterpolationMode,
        hull: Option<ConvexSupport>,
    ) -> Result<Self, CurveError> {
        match (mode, hull) {
            (InterpolationMode::Paper, _) => Self::new(lib, origin),
            (InterpolationMode::ExactHeight, Some(h)) => Self::exact_height(lib, origin, h),
            (InterpolationMode::ExactHeight, None) => Err(CurveError::Invalid {
                origin: origin.to_owned(),
                reason: "the exact_height interpolation needs the particle's hull; none was given"
                    .into(),
            }),
        }
    }

    /// The interpolation mode.
    pub fn mode(&self) -> InterpolationMode {
        if self.exact.is_some() {
            InterpolationMode::ExactHeight
        } else {
            InterpolationMode::Paper
        }
    }

    /// Number of support orientations.
    pub fn n_orientations(&self) -> usize {
        self.shape_m.len()
    }

    /// The common force grid, N.
    pub fn force_grid_n(&self) -> &[f64] {
        &self.force_grid_n
    }

    /// Smallest zero-force height h*(0) over all orientations, m: the
    /// smallest h_i(0) (paper; the weights are convex, so no h*(0) is
    /// smaller) or the hull's smallest width (exact height).
    pub fn min_h0_m(&self) -> f64 {
        match &self.exact {
            None => self.h0_m.iter().cloned().fold(f64::INFINITY, f64::min),
            Some(e) => e.hull.min_width_exact().0,
        }
    }

    /// Largest zero-force height h*(0) over all orientations, m: the
    /// largest h_i(0) (paper) or the hull's diameter (exact height).
    pub fn max_h0_m(&self) -> f64 {
        match &self.exact {
            None => self.h0_m.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            Some(e) => e.hull.max_width_exact().0,
        }
    }

    /// Weights g_i of the body-frame orientation `r_body` (need not be unit).
    /// `facet_hint` is the facet found last time for this particle (updated).
    #[inline]
    pub fn weights(&self, r_body: &Vector3<f64>, facet_hint: &mut usize) -> Weights {
        self.triangulation.weights(r_body, facet_hint)
    }

    /// Exact hull height h_p(r) = max v·r̂ − min v·r̂ of `r_body` (need not be
    /// unit), m, by hill climbing from the support vertices of the support
    /// orientation with the largest weight in `w`. `None` in paper mode.
    #[inline]
    pub fn hull_height_m(&self, r_body: &Vector3<f64>, w: &Weights) -> Option<f64> {
        let e = self.exact.as_ref()?;
        let [(a, ga), (b, gb), (c, gc)] = *w;
        let i = if ga >= gb && ga >= gc {
            a
        } else if gb >= gc {
            b
        } else {
            c
        };
        let mut hints = e.hints[i];
        let (lo, hi) = e.hull.extent(r_body, &mut hints);
        Some((hi - lo) / r_body.norm())
    }

    /// The interpolant of the body-frame orientation `r_body` (need not be
    /// unit): weights and base height (module docs). `facet_hint` as in
    /// [`CurveTable::weights`].
    #[inline]
    pub fn interpolant(&self, r_body: &Vector3<f64>, facet_hint: &mut usize) -> Interpolant {
        let w = self.weights(r_body, facet_hint);
        Interpolant {
            w,
            base_m: self.hull_height_m(r_body, &w).unwrap_or(0.0),
            scale: 1.0,
        }
    }

    /// This table seen at grain length scale `scale` (docs/model.md §5.2).
    /// `scale` must be finite and > 0 (the scene validates sizes before
    /// any run; see [`crate::particle::size`]).
    #[inline]
    pub fn scaled(&self, scale: f64) -> ScaledTable<'_> {
        debug_assert!(scale.is_finite() && scale > 0.0, "scale {scale}");
        ScaledTable { table: self, scale }
    }

    /// The curve of support orientation `i` (weight 1 there), as the modes
    /// define it: exactly the library's h_i (paper) or the hull height at
    /// r_i minus the approach (exact height).
    pub fn support_curve(&self, i: usize) -> InterpolatedCurve<'_> {
        let w = [(i, 1.0), (i, 0.0), (i, 0.0)];
        let base_m = self.hull_height_m(&self.r_body[i], &w).unwrap_or(0.0);
        self.curve(Interpolant {
            w,
            base_m,
            scale: 1.0,
        })
    }

    /// The interpolated curve of an interpolant.
    #[inline]
    pub fn curve(&self, ip: Interpolant) -> InterpolatedCurve<'_> {
        InterpolatedCurve {
            table: self,
            w: ip.w,
            base_m: ip.base_m,
            scale: ip.scale,
        }
    }

    /// Shortcut: the interpolated curve of orientation `r_body`.
    pub fn curve_at(&self, r_body: &Vector3<f64>, facet_hint: &mut usize) -> InterpolatedCurve<'_> {
        self.curve(self.interpolant(r_body, facet_hint))
    }
}

/// A [`CurveTable`] seen at one grain length scale s (docs/model.md §5.2):
/// every interpolant it gives carries s, every height it reports is s times
/// the library's. Borrowed and `Copy`.
#[derive(Debug, Clone, Copy)]
pub struct ScaledTable<'a> {
    table: &'a CurveTable,
    scale: f64,
}

impl<'a> ScaledTable<'a> {
    /// The underlying (library-scale) table.
    pub fn table(&self) -> &'a CurveTable {
        self.table
    }

    /// The length scale s.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// The force grid of the scaled grain, N: s²·F_j (where the library's
    /// curves end for this size).
    pub fn force_grid_n(&self) -> Vec<f64> {
        let s2 = self.scale * self.scale;
        self.table.force_grid_n.iter().map(|f| f * s2).collect()
    }

    /// Smallest zero-force height of the scaled grain, m (s · the table's).
    pub fn min_h0_m(&self) -> f64 {
        self.scale * self.table.min_h0_m()
    }

    /// Largest zero-force height of the scaled grain, m (s · the table's).
    pub fn max_h0_m(&self) -> f64 {
        self.scale * self.table.max_h0_m()
    }

    /// The interpolant of body-frame orientation `r_body` at this scale
    /// (as [`CurveTable::interpolant`]).
    #[inline]
    pub fn interpolant(&self, r_body: &Vector3<f64>, facet_hint: &mut usize) -> Interpolant {
        Interpolant {
            scale: self.scale,
            ..self.table.interpolant(r_body, facet_hint)
        }
    }

    /// The curve of orientation `r_body` at this scale.
    #[inline]
    pub fn curve_at(&self, r_body: &Vector3<f64>, facet_hint: &mut usize) -> InterpolatedCurve<'a> {
        self.table.curve(self.interpolant(r_body, facet_hint))
    }
}

/// The interpolated curve of one query orientation (docs/model.md §1.4, §5.1),
/// at the interpolant's grain scale (§5.2); borrowed, copyable,
/// allocation-free.
#[derive(Debug, Clone, Copy)]
pub struct InterpolatedCurve<'a> {
    table: &'a CurveTable,
    w: Weights,
    base_m: f64,
    scale: f64,
}

impl InterpolatedCurve<'_> {
    /// The weights.
    pub fn weights(&self) -> Weights {
        self.w
    }

    /// The interpolant (weights and base height).
    pub fn interpolant(&self) -> Interpolant {
        Interpolant {
            w: self.w,
            base_m: self.base_m,
            scale: self.scale,
        }
    }

    /// The grain's length scale s (docs/model.md §5.2).
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// h* at grid point j, m (library scale).
    #[inline]
    fn h_grid(&self, j: usize) -> f64 {
        let h = &self.table.shape_m;
        let [(a, ga), (b, gb), (c, gc)] = self.w;
        self.base_m + (ga * h[a][j] + gb * h[b][j] + gc * h[c][j])
    }

    /// Δz2* at grid point j, m (library scale).
    #[inline]
    fn dz2_grid(&self, j: usize) -> f64 {
        let d = &self.table.dz2_m;
        let [(a, ga), (b, gb), (c, gc)] = self.w;
        ga * d[a][j] + gb * d[b][j] + gc * d[c][j]
    }

    /// Zero-force height `h*(0)`, m: the contact threshold, and "the
    /// particle's height" of docs/model.md §2.3 (inlet restraint, motion type,
    /// contact onset). Exactly s·h_p(r) in exact-height mode.
    #[inline]
    pub fn h0_m(&self) -> f64 {
        self.scale * self.h0_unit_m()
    }

    /// h*(0) at the library's scale, m.
    #[inline]
    fn h0_unit_m(&self) -> f64 {
        let h0 = &self.table.shape0_m;
        let [(a, ga), (b, gb), (c, gc)] = self.w;
        self.base_m + (ga * h0[a] + gb * h0[b] + gc * h0[c])
    }

    /// Segment index j with `F_j ≤ force_n < F_{j+1}` (the last segment for
    /// forces beyond the grid) and whether the force is beyond the grid.
    #[inline]
    fn force_segment(&self, force_n: f64) -> (usize, bool) {
        let f = &self.table.force_grid_n;
        let n = f.len();
        if force_n >= f[n - 1] {
            return (n - 2, force_n > f[n - 1]);
        }
        // partition_point: first index with f > force.
        let k = f.partition_point(|&x| x <= force_n);
        (k.saturating_sub(1).min(n - 2), false)
    }

    /// `h*(F)`, m, for F ≥ 0 (linear in F between grid points; extended
    /// along the last segment beyond the grid, flagged by the bool); at
    /// scale s: `s·h*₁(F/s²)` ([`similarity_scaling_eq52`]).
    pub fn h_star_m(&self, force_n: f64) -> (f64, bool) {
        let f = &self.table.force_grid_n;
        let (f1, len) = similarity_scaling_eq52(force_n.max(0.0), self.scale);
        let (j, extra) = self.force_segment(f1);
        let (h_a, h_b) = (self.h_grid(j), self.h_grid(j + 1));
        let s = (f1 - f[j]) / (f[j + 1] - f[j]);
        (len * (h_a + s * (h_b - h_a)), extra)
    }

    /// `Δz2*(F)`, m: the steel indentation depth at force F (linear in F
    /// between grid points; the extension beyond the grid is flagged); at
    /// scale s: `s·Δz2*₁(F/s²)`.
    pub fn dz2_m(&self, force_n: f64) -> DepthAtForce {
        if force_n <= 0.0 {
            return DepthAtForce {
                dz2_m: 0.0,
                extrapolated: false,
            };
        }
        let f = &self.table.force_grid_n;
        let (f1, len) = similarity_scaling_eq52(force_n, self.scale);
        let (j, extrapolated) = self.force_segment(f1);
        let (a, b) = (self.dz2_grid(j), self.dz2_grid(j + 1));
        let s = (f1 - f[j]) / (f[j + 1] - f[j]);
        DepthAtForce {
            dz2_m: len * (a + s * (b - a)),
            extrapolated,
        }
    }

    /// `F_load(h)` (docs/model.md §1.4), the inverse of h*: 0 where `h ≥ h*(0)`.
    /// Binary search on the (lazily weighted) decreasing array h*(F_j);
    /// `segment_hint` is the segment found last time for this particle
    /// (checked first, updated). Beyond the last grid point the last
    /// segment is extended and the result is flagged. At scale s:
    /// `s²·F_load,1(h/s)`, slope `s·F'_load,1(h/s)`.
    #[inline]
    pub fn force_load_n(&self, gap_m: f64, segment_hint: &mut usize) -> ForceAtGap {
        let s_len = self.scale;
        let gap_m = gap_m / s_len;
        let f = &self.table.force_grid_n;
        let n = f.len();
        let h0 = self.h0_unit_m();
        if !(gap_m < h0) {
            return ForceAtGap {
                force_n: 0.0,
                dforce_dgap_n_per_m: 0.0,
                extrapolated: false,
            };
        }
        // Find j with h*(F_j) > gap ≥ h*(F_{j+1}).
        let mut j = (*segment_hint).min(n - 2);
        let mut ha = self.h_grid(j);
        let mut hb = self.h_grid(j + 1);
        if !(ha > gap_m && gap_m >= hb) {
            let h_last = self.h_grid(n - 1);
            if gap_m < h_last {
                j = n - 2;
            } else {
                // Invariant: h(lo) > gap ≥ h(hi).
                let (mut lo, mut hi) = (0usize, n - 1);
                while hi - lo > 1 {
                    let mid = (lo + hi) / 2;
                    if self.h_grid(mid) > gap_m {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                j = lo;
            }
            ha = self.h_grid(j);
            hb = self.h_grid(j + 1);
        }
        *segment_hint = j;
        let slope = (f[j + 1] - f[j]) / (hb - ha); // N/m, < 0
        let force_n = f[j] + slope * (gap_m - ha);
        ForceAtGap {
            force_n: s_len * s_len * force_n,
            dforce_dgap_n_per_m: s_len * slope,
            extrapolated: gap_m < hb,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curves::analytic;

    fn table() -> CurveTable {
        let lib =
            analytic::ellipsoid_library(1.1e-3, 1.6e-3, 2.4e-3, &analytic::default_force_grid_n())
                .unwrap();
        CurveTable::new(&lib, "test").unwrap()
    }

    #[test]
    fn inverse_round_trips_and_zero_above_threshold() {
        let t = table();
        let mut hint = 0;
        let c = t.curve_at(&Vector3::new(0.3, -0.5, 0.8), &mut hint);
        let mut seg = 0;
        for &f in &[0.5, 7.0, 120.0, 999.0, 4000.0] {
            let (h, extra) = c.h_star_m(f);
            assert!(!extra);
            let back = c.force_load_n(h, &mut seg);
            assert!(
                (back.force_n - f).abs() < 1e-9 * f.max(1.0),
                "{f} -> {}",
                back.force_n
            );
            assert!(back.dforce_dgap_n_per_m < 0.0);
        }
        assert_eq!(c.force_load_n(c.h0_m(), &mut seg).force_n, 0.0);
        assert_eq!(c.force_load_n(c.h0_m() + 1e-6, &mut seg).force_n, 0.0);
        // Just below the threshold the force is small and positive: continuous onset.
        let tiny = c.force_load_n(c.h0_m() - 1e-12, &mut seg).force_n;
        assert!(tiny > 0.0 && tiny < 1e-3);
    }

    #[test]
    fn extension_beyond_the_grid_is_flagged_and_linear() {
        let t = table();
        let mut hint = 0;
        let c = t.curve_at(&Vector3::new(0.0, 0.0, 1.0), &mut hint);
        let fmax = *t.force_grid_n().last().unwrap();
        let (h_last, _) = c.h_star_m(fmax);
        let mut seg = 0;
        let a = c.force_load_n(h_last - 1e-6, &mut seg);
        let b = c.force_load_n(h_last - 2e-6, &mut seg);
        assert!(a.extrapolated && b.extrapolated);
        assert!(a.force_n > fmax && b.force_n > a.force_n);
        assert!(((b.force_n - a.force_n) - (a.force_n - fmax)).abs() < 1e-6 * fmax);
        assert!(c.dz2_m(2.0 * fmax).extrapolated);
        assert!(!c.dz2_m(fmax).extrapolated);
    }

    #[test]
    fn exact_at_support_orientation() {
        let lib =
            analytic::ellipsoid_library(1.1e-3, 1.6e-3, 2.4e-3, &analytic::default_force_grid_n())
                .unwrap();
        let t = CurveTable::new(&lib, "test").unwrap();
        for (i, o) in lib.orientations.iter().enumerate() {
            let mut hint = 0;
            let c = t.curve_at(&Vector3::from(o.r_body), &mut hint);
            assert!((c.h0_m() - o.h_m[0]).abs() < 1e-15, "orientation {i}");
            let (h, _) = c.h_star_m(lib.force_grid_n[10]);
            assert!((h - o.h_m[10]).abs() < 1e-15);
        }
    }
}
