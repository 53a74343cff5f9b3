//! The dynamics model (docs/model.md §2): the specimen's vertical motion on the
//! rolling and sliding particles in the gap of a lapping tribometer.
//!
//! * [`config`]: [`SimConfig`] (every parameter, the defaults of docs/model.md, serde) and
//!   [`Effects`] (switchable model effects).
//! * [`tribometer`]: disc kinematics, footprint, chamfers, gap height.
//! * [`particles`]: particle sampling (Eq. 4) and per-particle state.
//! * [`integrator`]: the W-method steps, ROS2 (default) and ROS34PW2 (L-stable,
//!   embedded error estimate).
//! * [`sim`]: the event-driven simulation ([`simulate`]).
//! * [`output`]: time series, per-particle histories, summary, plot, and
//!   the topography tracks ([`output::tracks`]).
//!
//! # Integration scheme (docs/model.md §2.2)
//! State: `(z2, ż2, Q = ∫F_N dt, Φ_1 … Φ_n)`. Between events every particle's
//! motion type λ is fixed, so its centre is an exact function of time (a
//! rotation about the disc axis at (1 − λ)·ω_L), and a rolling particle's
//! rotation is `R(t) = R_z((t − t_a)·ω_L/2) · exp(Φ(t)·[e_ρ(θ_a)]×) · R_a`
//! (exact for the rolling rule ω_xy = (v1y, −v1x)/h, ω_z = ω_L/2), with one
//! scalar rolling angle per particle `dΦ/dt = |v1|/h(x(t), y(t))` integrated
//! in the ODE with the specimen. Nothing is frozen over a step: the paper's
//! first-order bias is gone (convergence shown in tests/dynamics_*.rs).
//! Contact onset/release and the inlet-hold release are located as events
//! on the step's cubic Hermite interpolant and the step is retaken up to
//! the event. The contact test uses a fixed switching band of width
//! B = 2 µm in the clearance `c = h_local − h*_k(0)` (`SWITCH_BAND_M` in
//! [`sim`]): a carried particle starts rolling at the root c = 0 (as soon
//! as it is loaded), a rolling one is carried again at c = +B, i.e. it
//! rolls on force-free through 0 ≤ c ≤ B. Without the band the rule
//! λ = 1/2 ⇔ loaded chatters where rolling opens the gap that carrying
//! closes (a sliding mode at c = 0, millions of flips per run); with it
//! the chatter has amplitude B and the statistics agree with those of a
//! 0.6 µm band within their seed scatter (docs/validation/dynamics.md). A
//! contact flip changes neither the active particles nor the forces at the
//! event time, so the right-hand side there is patched (the flipped
//! particle's rolling rate) instead of re-evaluated. Footprint crossings and
//! re-entry are scheduled exactly (analytic in time). Forces change
//! discontinuously only at scheduled events (a particle entering through a
//! side edge or leaving the footprint while loaded, a particle being held
//! at the inlet edge).
//!
//! # Work per step
//! A step and the output sampling touch only the particles under or held at
//! the footprint that can carry force: the next positional event comes from
//! a priority queue, the particle lists change by insertion at events, and a
//! carried particle whose h*(0) lies below every z2 a step visits is asleep
//! (it carries no force and has no event in that step, so leaving it out
//! changes no number; checked after each trial step, which is retaken with
//! it awake when the gap could have reached it). Measured in
//! docs/validation/scaling.md.
//!
//! # Model choice: the inlet hold carries load
//! docs/model.md §2.3 holds a particle at the inlet edge (y = −L/2) while its height
//! h*_k(0) exceeds the gap there, `h_edge = z2 + full chamfer rise`. Such a
//! particle is by definition taller than the gap at the edge, i.e. it is
//! squeezed between the disc and the specimen's inlet chamfer edge, so it
//! carries the load `F_k = q_k·F_load(h_edge, r_k)` with the same Eq. 2
//! weighting q_k and the same curve evaluation (§1.4 inversion of its
//! interpolated curve, fixed r_k: it does not rotate) as any loaded
//! particle. It counts as loaded for n_loaded and the statistics, its
//! force enters the Jacobian (dF/dh at h_edge), its Δz2 for the topography
//! is Δz2*(F_load(h_edge)) at its held position, and it reports λ = 1 (at
//! rest with the specimen). It is released (an event located like the
//! contact events) when `h*_k(0) ≤ h_edge`, where its force is 0: the
//! force is continuous at release and jumps on only at the scheduled
//! hold (entry) event. With force-free held particles, a specimen whose
//! gap closed below every particle's height would fall onto the disc; with
//! the hold load it rests on the held particles and "loaded",
//! "rolling/held" and "too tall to enter" agree. The scene key
//! `inlet_hold_load = "none"` ([`config::InletHoldLoad::None`]) selects the
//! force-free hold (a specimen that then reaches the disc ends the run with
//! [`DynamicsError::SpecimenOnDisc`]); docs/validation/inlet-hold.md
//! compares both on the paper's tests.

pub mod config;
pub mod integrator;
pub mod output;
pub mod particles;
pub mod sim;
pub mod tribometer;

pub use config::{Effects, EventSteps, InitialParticle, InletHoldLoad, SanityLimits, SimConfig};
pub use integrator::Method;
pub use sim::{
    assign_kinds, simulate, simulate_mixture, simulate_with, KindResult, MixtureResult,
    ParticleKind, SimResult,
};

/// Errors of the dynamics stage.
#[derive(Debug, thiserror::Error)]
pub enum DynamicsError {
    /// A configuration value is out of range.
    #[error("invalid simulation parameter {field} = {value}: {reason}")]
    InvalidConfig {
        /// The field of [`SimConfig`].
        field: String,
        /// Its value.
        value: String,
        /// What is allowed.
        reason: String,
    },
    /// The curve library is unusable.
    #[error(transparent)]
    Curve(#[from] crate::curves::CurveError),
    /// No orientation fits under the initial gap.
    #[error(
        "particle {particle} does not fit under the initial gap {gap_m:e} m at ({x_m:e}, {y_m:e}) \
         after {attempts} orientation redraws (the smallest library height is {h_min_m:e} m): \
         increase h0_initial_m or switch off effects.initial_overlap_redraw"
    )]
    NoFit {
        /// Particle index.
        particle: usize,
        /// Local gap, m.
        gap_m: f64,
        /// Position x, m.
        x_m: f64,
        /// Position y, m.
        y_m: f64,
        /// Redraws tried.
        attempts: usize,
        /// Smallest zero-force height of the library, m.
        h_min_m: f64,
    },
    /// The specimen reached the disc surface: the particles did not carry it.
    #[error(
        "the specimen reached the disc at t = {t_s:.6} s (z2 = {z2_m:e} m ≤ 0): {n_particles} \
         particle(s) did not carry F_g = {f_g_n} N there, and the model has no specimen–disc \
         contact; use more particles (n_particles), a lower F_g, or check the sector and the \
         inlet restraint"
    )]
    SpecimenOnDisc {
        /// Time, s.
        t_s: f64,
        /// z2 at that time, m.
        z2_m: f64,
        /// n_p.
        n_particles: usize,
        /// F_g, N.
        f_g_n: f64,
    },
    /// The integrator could not continue.
    #[error(
        "integrator failed at t = {t_s} s: {reason} (try a looser rtol, or check the library \
         for extreme stiffness)"
    )]
    Integrator {
        /// Time, s.
        t_s: f64,
        /// What happened.
        reason: String,
    },
    /// Writing an output file or drawing the plot failed.
    #[error(transparent)]
    File(#[from] crate::util::OutputFileError),
}
