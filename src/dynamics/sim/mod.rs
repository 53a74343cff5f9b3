//! The event-driven simulation of docs/model.md §2 (see the module docs of
//! [`crate::dynamics`] for the scheme). Entry point: [`simulate`].

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::config::{EventSteps, InitialParticle, SimConfig};
use super::integrator::Method;
use super::integrator::StepWork;
use super::particles::{
    draw_rotation, sample_radius_eq4, sample_theta_eq4, Motion, ParticleState, Sector,
};
use super::tribometer::Tribometer;
use super::DynamicsError;
use crate::curves::eval::{CurveTable, Interpolant};
use crate::particle::size::{SizeDistribution, SizeStats};
use nalgebra::Matrix3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Absolute event tolerance of the contact root `h_local − h*_k(0)`, m.
const EVENT_TOL_M: f64 = 1e-13;
/// Width B of the switching band of the contact test, m: a carried
/// particle starts rolling as soon as it is loaded (clearance
/// `h_local − h*_k(0)` < 0), a rolling one is carried again once its
/// clearance exceeds +B (it rolls on, force-free, through the band).
///
/// The band bounds the chatter of the rule λ = 0.5 ⇔ loaded where it has
/// no classical solution (a sliding mode at clearance 0). B is a model
/// constant, small against the elastic–plastic approach of a particle at
/// the loads that matter; why 2 µm, and the statistics' insensitivity to
/// it, are measured in docs/validation/dynamics.md.
const SWITCH_BAND_M: f64 = 2e-6;

/// The contact-event threshold of a particle that has just taken `motion`
/// (see [`SWITCH_BAND_M`]), m.
fn switch_threshold_m(motion: Motion) -> f64 {
    if motion == Motion::Rolling {
        SWITCH_BAND_M
    } else {
        EVENT_TOL_M
    }
}

/// Absolute-tolerance scales of the integrator state (multiplied by rtol).
const SCALE_Z2_M: f64 = 1e-3;
const SCALE_V_M_PER_S: f64 = 0.3;
const SCALE_PHI_RAD: f64 = 1.0;

/// Counters of a run (all reported in the summary).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Counters {
    /// Accepted integrator steps.
    pub steps_accepted: u64,
    /// Rejected integrator steps (error too large or non-finite).
    pub steps_rejected: u64,
    /// Steps retaken to end exactly at a located event.
    pub steps_to_events: u64,
    /// Contact or hold events found between the step ends: the clearance
    /// crossed its threshold and came back within one step.
    pub interior_events: u64,
    /// Evaluations of the right-hand side (all stages, also of rejected steps).
    pub rhs_evaluations: u64,
    /// Particle force evaluations (the evaluated particles under or held at
    /// the footprint, per rhs evaluation; carried particles far below the
    /// gap are not evaluated).
    pub particle_force_evaluations: u64,
    /// Grain force evaluations: of the particles (bodies) evaluated, the
    /// grains looked into (a particle, or a member of a statistical sample
    /// particle, docs/model.md §5.5, that rolls or lies under the gap; a
    /// carried grain clear of the gap is not).
    pub grain_force_evaluations: u64,
    /// Σ over accepted steps of the number of particles under or held at
    /// the footprint (divided by `steps_accepted`: their mean number).
    pub footprint_particle_steps: u64,
    /// Contact onsets (λ: 0 → 0.5).
    pub contact_onsets: u64,
    /// Contact releases (λ: 0.5 → 0).
    pub contact_releases: u64,
    /// Contact flips applied inside a step instead of ending it
    /// (`EventSteps::InStep`; included in the onsets and releases).
    pub flips_in_step: u64,
    /// Of `flips_in_step`, those of statistical sample particles (bodies of
    /// members, docs/model.md §5.5).
    pub body_flips_in_step: u64,
    /// Spells kept inside one step: a flip and its flip back (an onset and
    /// its release, or a release and the next onset) both inside the step
    /// (two of `flips_in_step`).
    pub spells_in_step: u64,
    /// Entries into the footprint.
    pub footprint_entries: u64,
    /// Entries through a side edge with interference (force jumps on).
    pub loaded_side_entries: u64,
    /// Exits from the footprint.
    pub footprint_exits: u64,
    /// Exits while loaded (force jumps off).
    pub loaded_exits: u64,
    /// Re-entries (θ > θ_max).
    pub reentries: u64,
    /// Footprint entries and exits processed inside a step instead of
    /// ending it (`EventSteps::InStep`: the particle carries no force across
    /// the event; included in the entries and exits).
    pub positional_in_step: u64,
    /// Of those, the entries and exits of particles the gap may reach, which
    /// are evaluated across the event (no force at the event point: h*(0)
    /// below every z2 of the step plus the chamfer rise there).
    pub positional_transits: u64,
    /// Trial steps dropped because the gap of the step could reach a
    /// particle whose entry or exit was taken inside it (the step is retaken
    /// ending at that event).
    pub positional_in_step_retakes: u64,
    /// Orientation redraws at t = 0 for particles taller than the initial gap.
    pub initial_overlap_redraws: u64,
    /// Particles held at the inlet edge.
    pub inlet_holds: u64,
    /// Held particles released.
    pub inlet_releases: u64,
    /// Particle force evaluations with a load (F_load > 0).
    pub loaded_force_evaluations: u64,
    /// Force evaluations beyond the last library point (all rhs evaluations).
    pub extrapolated_evaluations: u64,
    /// Output samples (particle, time) whose force or Δz2 lay beyond the library.
    pub extrapolated_output_samples: u64,
    /// Largest loading force F_load of one particle at an output time, N:
    /// unweighted, i.e. before the load/unload weight q (the particle traces
    /// of `timeseries.png` show q·F_load).
    pub max_particle_f_load_unweighted_n: f64,
    /// Share of Σ F_N over the output times of the statistics window
    /// carried by particles held at the inlet edge (0 when no force).
    pub held_force_share: f64,
    /// Time of the first contact onset, s (None: no contact).
    pub first_contact_t_s: Option<f64>,
    /// Smallest accepted step, s.
    pub min_step_s: f64,
    /// Largest accepted step, s.
    pub max_step_s: f64,
}

/// The uniformly spaced time series.
#[derive(Debug, Clone, Default)]
pub struct TimeSeries {
    /// Output times, s.
    pub t_s: Vec<f64>,
    /// Gap height h0 = z2, m.
    pub h0_m: Vec<f64>,
    /// ḣ0 = ż2, m/s.
    pub h0dot_m_per_s: Vec<f64>,
    /// Total normal force F_N = Σ F_k, N.
    pub fn_n: Vec<f64>,
    /// Number of loaded particles (F_load > 0).
    pub n_loaded: Vec<u32>,
    /// Q = ∫F_N dt at each output time, N·s.
    pub impulse_n_s: Vec<f64>,
}

/// One particle at one output time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParticleSample {
    /// Kind index (docs/model.md §5.3; 0 without a mixture).
    pub kind: usize,
    /// Grain length scale s against the kind's table particle (§5.2).
    pub scale: f64,
    /// Time, s.
    pub t_s: f64,
    /// Particle index k.
    pub particle: usize,
    /// Centre x, m (tribometer frame).
    pub x_m: f64,
    /// Centre y, m.
    pub y_m: f64,
    /// Orientation vector r = Rᵀ·e_z (body frame).
    pub r_body: [f64; 3],
    /// Rotation body → world.
    pub rot_body_to_world: Matrix3<f64>,
    /// Motion type λ.
    pub lambda: f64,
    /// Force on the specimen F_k = q·F_load, N.
    pub f_n: f64,
    /// Loading force F_load, N.
    pub f_load_n: f64,
    /// Indentation depth into the specimen Δz2*(F_load), m.
    pub dz2_m: f64,
}

/// The momentum balance check of docs/model.md §2.2.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MomentumCheck {
    /// Window start, s.
    pub t_start_s: f64,
    /// Window end T, s.
    pub t_end_s: f64,
    /// `F_g + m2·(ż2(T) − ż2(t0))/(T − t0)`, N.
    pub fg_plus_inertia_n: f64,
    /// Time mean of F_N from the quadrature state Q, N.
    pub mean_fn_quadrature_n: f64,
    /// |difference| / F_g.
    pub relative_error: f64,
}

/// Everything a run produces (written by [`super::output::write_outputs`]).
#[derive(Debug, Clone)]
pub struct SimResult {
    /// The configuration.
    pub config: SimConfig,
    /// Uniformly spaced time series.
    pub timeseries: TimeSeries,
    /// Per-particle samples, time-major (empty when histories are off).
    pub histories: Vec<ParticleSample>,
    /// Per-kind results of a mixture or a size distribution (None for one
    /// kind at one size: the outputs are then those of the plain model).
    pub mixture: Option<MixtureResult>,
    /// Counters.
    pub counters: Counters,
    /// Momentum balance over the whole run.
    pub momentum: MomentumCheck,
    /// Momentum balance over the statistics window (after settling).
    pub momentum_window: MomentumCheck,
    /// Index of the first output time in the statistics window.
    pub stats_start_index: usize,
    /// Wall time of the run, s.
    pub wall_time_s: f64,
}

mod events;
mod model;
mod outputs;
mod sample;

/// What a run reports per particle kind (docs/model.md §5.3).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct KindResult {
    /// Kind name.
    pub name: String,
    /// Number fraction asked for.
    pub fraction: f64,
    /// Particles of this kind.
    pub n_particles: usize,
    /// `single`, `lognormal` or `table`.
    pub size_distribution: String,
    /// Equivalent-volume diameter of the kind's table particle, m.
    pub reference_size_m: f64,
    /// Statistics of every size drawn (t = 0 and re-entries), m; n = 0 for `single`.
    pub drawn_sizes: SizeStats,
}

/// Per-kind results of a run with several kinds or a size distribution.
#[derive(Debug, Clone, PartialEq)]
pub struct MixtureResult {
    /// One entry per kind.
    pub kinds: Vec<KindResult>,
    /// `fn_by_kind_n[i][j]`: Σ F_k over the particles of kind i at output
    /// time j, N (they sum to the total F_N).
    pub fn_by_kind_n: Vec<Vec<f64>>,
    /// Kind of every particle.
    pub particle_kind: Vec<usize>,
}

/// The kind of each of `n` particles for number `fractions` (summing to
/// 1): counts by largest remainder (`round` of n·f_i, so the fractions
/// hold to 1/n), the order shuffled with the seeded stream `u64::MAX`
/// (the particle streams are 0 … n−1). One kind: all 0, nothing drawn.
pub fn assign_kinds(n: usize, fractions: &[f64], seed: u64) -> Vec<usize> {
    if fractions.len() <= 1 {
        return vec![0; n];
    }
    let exact: Vec<f64> = fractions.iter().map(|f| f * n as f64).collect();
    let mut count: Vec<usize> = exact.iter().map(|x| x.floor() as usize).collect();
    let mut rest: Vec<(usize, f64)> = exact
        .iter()
        .enumerate()
        .map(|(i, x)| (i, x - x.floor()))
        .collect();
    rest.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut missing = n - count.iter().sum::<usize>().min(n);
    for (i, _) in rest {
        if missing == 0 {
            break;
        }
        count[i] += 1;
        missing -= 1;
    }
    let mut kinds: Vec<usize> = count
        .iter()
        .enumerate()
        .flat_map(|(i, &c)| std::iter::repeat_n(i, c))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(u64::MAX);
    // Fisher–Yates.
    for i in (1..kinds.len()).rev() {
        let j = rng.random_range(0..=i);
        kinds.swap(i, j);
    }
    kinds
}

use events::StepEnds;
use model::{Linearisation, Model, PosEvent, Slot};
use outputs::Outputs;

/// Eq. 2 weighting `q = 1/2 + 1/2·(−(ż2 − ż1))/|v2 − v1|` with ż1 = 0 and
/// `|v2 − v1| = √(|v1|² + ż2²)` (the disc moves horizontally, the specimen
/// vertically); returns `(q, ∂q/∂ż2)`. Guarded: q = 1/2 when both bodies
/// are at rest relative to each other. F_unload = 0 (ideal plasticity), so
/// the particle force is `q·F_load`.
#[inline]
pub fn load_weight_eq2(zdot2_m_per_s: f64, disc_speed_m_per_s: f64) -> (f64, f64) {
    let rel2 = disc_speed_m_per_s * disc_speed_m_per_s + zdot2_m_per_s * zdot2_m_per_s;
    if !(rel2 > 1e-300) {
        return (0.5, 0.0);
    }
    let rel = rel2.sqrt();
    let q = 0.5 - 0.5 * zdot2_m_per_s / rel;
    let dq = -0.5 * disc_speed_m_per_s * disc_speed_m_per_s / (rel2 * rel);
    (q.clamp(0.0, 1.0), dq)
}

/// Eq. 3 as a first-order system: `(ż2, z̈2)` with `m2·z̈2 = −m2·g + F_N`.
#[inline]
pub fn equation_of_motion_eq3(
    zdot2_m_per_s: f64,
    f_n: f64,
    m2_kg: f64,
    g_m_per_s2: f64,
) -> (f64, f64) {
    (zdot2_m_per_s, -g_m_per_s2 + f_n / m2_kg)
}

/// Runs the dynamics model (docs/model.md §2) with `config` on the curve table
/// `table` (built from the library with [`CurveTable::new`]).
///
/// Deterministic: the same config (seed) gives bit-identical results; one
/// ChaCha8 stream per particle (stream k), single-threaded.
pub fn simulate(config: &SimConfig, table: &CurveTable) -> Result<SimResult, DynamicsError> {
    simulate_with(config, table, &[])
}

/// [`simulate`] with prescribed initial states for the first
/// `initial.len()` particles (tests and hard cases: a particle exactly at a
/// support orientation, on a facet edge, at β = ±π/2, …); the others are
/// drawn from Eq. 4. Prescribed particles are never redrawn at t = 0.
pub fn simulate_with(
    config: &SimConfig,
    table: &CurveTable,
    initial: &[InitialParticle],
) -> Result<SimResult, DynamicsError> {
    simulate_mixture(config, &[ParticleKind::single(table)], initial)
}

/// One particle kind of a run (docs/model.md §5.2, §5.3): its curve table,
/// grain size distribution (by equivalent-volume diameter) against the
/// size of the table's particle, and number fraction.
#[derive(Debug, Clone)]
pub struct ParticleKind<'a> {
    /// Name in outputs.
    pub name: String,
    /// The kind's curve table (at its particle's size).
    pub table: &'a CurveTable,
    /// Grain sizes; [`SizeDistribution::Single`]: the table's particle.
    pub size: SizeDistribution,
    /// Equivalent-volume diameter of the table's particle d_ref, m: a
    /// grain of size d is that particle scaled by d / d_ref.
    pub reference_size_m: f64,
    /// Number fraction (the fractions of a run sum to 1).
    pub fraction: f64,
}

impl<'a> ParticleKind<'a> {
    /// Every particle is `table`'s particle (one kind, one size).
    pub fn single(table: &'a CurveTable) -> Self {
        ParticleKind {
            name: "particle".into(),
            table,
            size: SizeDistribution::Single,
            reference_size_m: 1.0,
            fraction: 1.0,
        }
    }

    /// The grain's scale s = d / d_ref of a size draw (1 for `Single`).
    fn draw_scale(&self, rng: &mut ChaCha8Rng) -> f64 {
        match self.size.sample_m(rng) {
            Some(d) => d / self.reference_size_m,
            None => 1.0,
        }
    }
}

fn check_kinds(kinds: &[ParticleKind]) -> Result<(), DynamicsError> {
    let bad = |field: String, value: String, reason: String| DynamicsError::InvalidConfig {
        field,
        value,
        reason,
    };
    if kinds.is_empty() {
        return Err(bad(
            "kinds".into(),
            "0".into(),
            "a run needs at least one particle kind".into(),
        ));
    }
    let mut sum = 0.0;
    for (i, k) in kinds.iter().enumerate() {
        if !(k.fraction > 0.0 && k.fraction <= 1.0) {
            return Err(bad(
                format!("kinds[{i}].fraction"),
                k.fraction.to_string(),
                "a number fraction in (0, 1]".into(),
            ));
        }
        if !(k.reference_size_m > 0.0 && k.reference_size_m.is_finite()) {
            return Err(bad(
                format!("kinds[{i}].reference_size_m"),
                k.reference_size_m.to_string(),
                "the table particle's equivalent-volume diameter, > 0 m".into(),
            ));
        }
        k.size.validate(&format!("kinds[{i}].size")).map_err(|e| {
            bad(
                format!("kinds[{i}].size"),
                k.size.name().into(),
                e.to_string(),
            )
        })?;
        sum += k.fraction;
    }
    if (sum - 1.0).abs() > 1e-9 {
        return Err(bad(
            "kinds[].fraction".into(),
            sum.to_string(),
            "the number fractions must sum to 1".into(),
        ));
    }
    Ok(())
}

/// [`simulate_with`] for a mixture of particle kinds (docs/model.md §5.3):
/// particle k's kind is fixed for the run ([`assign_kinds`]); its size is
/// drawn from its kind's distribution from its own stream after its
/// orientation, at t = 0 and at every re-entry redraw. One kind with
/// `Single` sizes draws nothing extra: the run is bit-identical to
/// [`simulate_with`] on that kind's table.
pub fn simulate_mixture(
    config: &SimConfig,
    kinds: &[ParticleKind],
    initial: &[InitialParticle],
) -> Result<SimResult, DynamicsError> {
    check_kinds(kinds)?;
    config.validate()?;
    if initial.len() > config.n_particles {
        return Err(DynamicsError::InvalidConfig {
            field: "initial_particles".into(),
            value: initial.len().to_string(),
            reason: format!(
                "more prescribed particles than n_particles = {}",
                config.n_particles
            ),
        });
    }
    for (i, p) in initial.iter().enumerate() {
        p.validate(i)?;
    }
    if config.sample_size > 1 && !initial.is_empty() {
        return Err(DynamicsError::InvalidConfig {
            field: "sample_size".into(),
            value: config.sample_size.to_string(),
            reason: "prescribed initial particles need sample_size = 1".into(),
        });
    }
    let wall = std::time::Instant::now();
    let cfg = config;
    let tri = Tribometer::new(cfg);
    let sector = Sector {
        r_min_m: cfg.sector_r_min_m,
        r_max_m: cfg.sector_r_max_m,
        theta_min_rad: cfg.sector_theta_min_rad,
        theta_max_rad: cfg.sector_theta_max_rad,
    };
    // Moving bodies: n_p, or the sample particles (docs/model.md §5.5).
    let n = cfg.n_bodies();
    let h_max = cfg
        .max_step_s
        .unwrap_or(1e-4 / (cfg.omega_l_rad_per_s() * cfg.sector_r_max_m));
    let tri_check = Tribometer::new(cfg);
    let kind_of = assign_kinds(
        cfg.n_particles,
        &kinds.iter().map(|k| k.fraction).collect::<Vec<_>>(),
        cfg.seed,
    );
    let mut model = Model {
        cfg,
        tri,
        kinds,
        drawn_sizes_m: vec![Vec::new(); kinds.len()],
        sector,
        m2: cfg.mass_m2_kg(),
        g: cfg.gravity_m_per_s2,
        omega_l: cfg.omega_l_rad_per_s(),
        slots: Vec::with_capacity(n),
        active: Vec::with_capacity(n),
        held: Vec::with_capacity(n),
        awake: Vec::with_capacity(n),
        sleepers: std::collections::BinaryHeap::with_capacity(n),
        listed: Vec::with_capacity(n),
        state_idx: Vec::with_capacity(n + 3),
        queue: std::collections::BinaryHeap::with_capacity(2 * n),
        free_queue: std::collections::BinaryHeap::with_capacity(n),
        free_reentries: cfg.event_steps == EventSteps::InStep
            && reentries_far_from_footprint(&tri_check, &sector, h_max),
        free_positional: cfg.event_steps == EventSteps::InStep,
        in_step_positional: std::collections::VecDeque::new(),
        transit_in: Vec::new(),
        in_step_block_t_s: f64::INFINITY,
        last_z_low_m: f64::NEG_INFINITY,
        stage: (0..cfg.method.stage_evaluations())
            .map(|_| model::StageTerms::new(cfg.event_steps == EventSteps::InStep))
            .collect(),
        pending: Vec::with_capacity(n),
        c: Counters {
            min_step_s: f64::INFINITY,
            ..Default::default()
        },
    };
    let mut y = vec![0.0; 3 + n];
    y[0] = cfg.h0_initial_m;
    y[1] = cfg.h0dot_initial_m_per_s;

    // Initial particles (Eq. 4), with the initial-overlap redraw.
    let singles = if cfg.sample_size > 1 || sample::grouped_for_tests() {
        model.init_sample_bodies(&kind_of, &y)?;
        0
    } else {
        n
    };
    for (k, &kind) in kind_of.iter().enumerate().take(singles) {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        rng.set_stream(k as u64);
        let mut rho = sample_radius_eq4(&sector, rng.random());
        let mut theta = sample_theta_eq4(&sector, rng.random());
        let mut rot = draw_rotation(&mut rng);
        let scale = kinds[kind].draw_scale(&mut rng);
        if !kinds[kind].size.is_single() {
            model.drawn_sizes_m[kind].push(scale * kinds[kind].reference_size_m);
        }
        let prescribed = initial.get(k);
        if let Some(p) = prescribed {
            rho = p.rho_m;
            theta = p.theta_rad;
            rot = Matrix3::from_fn(|r, c| p.rot_body_to_world[r][c]);
        }
        let st = ParticleState {
            rho_m: rho,
            theta_anchor_rad: theta,
            t_anchor_s: 0.0,
            omega_pos_rad_per_s: model.omega_l,
            rot_anchor: rot,
            motion: Motion::Carried,
            intervals: model.tri.footprint_intervals(rho),
            in_footprint: false,
            next_event_t_s: f64::INFINITY,
            facet_hint: 0,
            segment_hint: 0,
            hysteresis_m: EVENT_TOL_M,
            rng,
        };
        model.slots.push(Slot {
            st,
            ip: Interpolant {
                w: [(0, 1.0), (0, 0.0), (0, 0.0)],
                base_m: 0.0,
                scale,
            },
            kind,
            scale,
            h0_m: 0.0,
            next_kind: PosEvent::None,
            next_interval: 0,
            current: None,
            asleep: false,
            members: Vec::new(),
            pending: None,
            transit: None,
        });
        model.set_motion(k, Motion::Carried);
        model.locate(k, 0.0);
        if model.slots[k].st.in_footprint {
            let [x, yk] = model.tri.position_m(rho, theta);
            let gap = y[0] + model.tri.chamfer_rise_m(yk);
            if cfg.effects.initial_overlap_redraw && prescribed.is_none() {
                let mut attempts = 0;
                while model.slots[k].h0_m >= gap {
                    attempts += 1;
                    if attempts > 100_000 {
                        return Err(DynamicsError::NoFit {
                            particle: k,
                            gap_m: gap,
                            x_m: x,
                            y_m: yk,
                            attempts,
                            h_min_m: kinds[kind].table.scaled(scale).min_h0_m(),
                        });
                    }
                    let s = &mut model.slots[k];
                    s.st.rot_anchor = draw_rotation(&mut s.st.rng);
                    model.set_motion(k, Motion::Carried);
                    model.c.initial_overlap_redraws += 1;
                }
            } else if model.slots[k].h0_m > gap && cfg.effects.rolling {
                model.set_motion(k, Motion::Rolling);
                model.c.contact_onsets += 1;
            }
        }
        model.schedule(k, 0.0);
    }
    model.rebuild_lists();

    // Integration.
    let t_end = cfg.duration_s();
    let dim = 3 + n;
    // lin0: Jacobian and event clearances at the step start (t, y);
    // lin1: at the step end.
    let mut lin0 = Linearisation::new(n);
    let mut lin1 = Linearisation::new(n);
    let mut f0 = vec![0.0; dim];
    let mut f1 = vec![0.0; dim];
    let mut y1 = vec![0.0; dim];
    let mut err = vec![0.0; dim];
    let mut work = StepWork::new(cfg.method, dim);
    let mut t = 0.0_f64;
    model.rhs(t, &y, &mut f0, Some(&mut lin0));

    let n_out = (t_end / cfg.output_dt_s).floor() as usize + 1;
    let record_kinds = kinds.len() > 1 || !kinds[0].size.is_single();
    let mut out = Outputs::new(cfg, n_out, kinds.len(), record_kinds);
    out.sample(&mut model, 0.0, &y, &y, &f0, &f0, 0.0, 0.0);

    let mut tau = (1e-6_f64).min(h_max);
    let mut events: Vec<(f64, usize)> = Vec::with_capacity(n);
    let in_step = cfg.event_steps == EventSteps::InStep;
    let v0 = y[1];
    while t < t_end {
        if model.free_positional {
            // Entries and exits that may fall inside the step (the margin
            // of the sleep pass for the lowest z2 of the step).
            let tau_g = tau.min(h_max);
            let margin = 2.0 * y[1].abs() * tau_g + f0[1].abs() * tau_g * tau_g + 1e-9 * y[0].abs();
            model.gather_in_step_positional(y[0] - margin, t + tau_g, &y, &mut f0, &mut lin0);
        }
        // Next scheduled positional event that ends a step.
        let t_pos = model.next_positional_t();
        let mut step = tau.min(h_max);
        let mut hits_pos = false;
        if t + step >= t_pos - 1e-13 {
            step = t_pos - t;
            hits_pos = true;
        }
        let mut hits_end = false;
        if t + step >= t_end - 1e-13 {
            step = t_end - t;
            hits_end = true;
            hits_pos = t_pos <= t_end + 1e-13;
        }
        if step <= 0.0 {
            // Event exactly now.
            process_positional(&mut model, t, &mut y);
            model.rhs(t, &y, &mut f0, Some(&mut lin0));
            continue;
        }
        if step < 1e-15 * (1.0 + t) && !hits_pos && !hits_end {
            return Err(DynamicsError::Integrator {
                t_s: t,
                reason: format!("step size underflow ({step:e} s)"),
            });
        }
        model.sleep_pass(t, &y, &mut f0, &mut lin0, step);
        let e = model.trial_step(
            t, step, &y, &mut f0, &mut lin0, &mut work, &mut y1, &mut err,
        );
        if !(e <= 1.0) {
            model.c.steps_rejected += 1;
            tau = step * reject_factor(cfg.method, e);
            continue;
        }
        let t1 = if hits_end {
            t_end
        } else if hits_pos {
            t_pos
        } else {
            t + step
        };
        model.rhs(t1, &y1, &mut f1, Some(&mut lin1));
        // Contact / hold events inside the step.
        collect_events(
            &mut model,
            &StepEnds {
                t0_s: t,
                tau_s: step,
                y0: &y,
                y1: &y1,
                f0: &f0,
                f1: &f1,
            },
            &lin0,
            &lin1,
            &mut events,
        );
        let first = earliest(&events);
        let mut tau_prop = step * cfg.method.step_factor(e);
        let mut flip_at_end = first.map(|(_, k)| k);
        if let Some((te, k)) = first {
            if te - t <= 1e-13 * (1.0 + t) {
                // Fires at the start of the step: flip now, no step.
                model.event_and_update(k, t, &mut y, &mut f0, &mut lin0);
                continue;
            }
            let inside = te < t1 - 1e-13 * (1.0 + t);
            let mut to_event = inside;
            // A flip at the step end needs no retake (either mode): it is
            // applied after the step. Only interior flips are retaken in
            // the step, so a fall-back to the exact scheme always retakes
            // the step up to the event (`y1` of a failed retake is dropped).
            if in_step && inside {
                let mut bufs = StepBuffers {
                    f0: &mut f0,
                    lin0: &mut lin0,
                    work: &mut work,
                    y1: &mut y1,
                    err: &mut err,
                    f1: &mut f1,
                    lin1: &mut lin1,
                };
                match retake_in_step(&mut model, t, step, t1, &y, &mut bufs, &mut events) {
                    Retake::Accepted(e2) => {
                        tau_prop = step * cfg.method.step_factor(e2);
                        to_event = false;
                        flip_at_end = None;
                    }
                    Retake::Rejected(e2) => {
                        model.c.steps_rejected += 1;
                        tau = step * reject_factor(cfg.method, e2);
                        continue;
                    }
                    Retake::EndsAtEvent => {}
                }
            }
            if to_event {
                // Retake the step up to the event.
                let s2 = te - t;
                let e2 =
                    model.trial_step(t, s2, &y, &mut f0, &mut lin0, &mut work, &mut y1, &mut err);
                if !(e2 <= 1.0) {
                    model.c.steps_rejected += 1;
                    tau = 0.5 * s2;
                    continue;
                }
                if let Some(tb) = model.in_step_positional_reached(te) {
                    model.c.positional_in_step_retakes += 1;
                    model.in_step_block_t_s = tb;
                    continue;
                }
                model.in_step_block_t_s = f64::INFINITY;
                model.rhs(te, &y1, &mut f1, Some(&mut lin1));
                model.c.steps_to_events += 1;
                let (f, lin) = (&mut [&mut f0, &mut f1], &mut [&mut lin0, &mut lin1]);
                advance(
                    &mut out, &mut model, config, &mut t, &mut y, &y1, f, lin, s2, te,
                )?;
                model.event_and_update(k, t, &mut y, &mut f0, &mut lin0);
                tau = tau_prop.max(s2);
                continue;
            }
        }
        if let Some(tb) = model.in_step_positional_reached(t1) {
            model.clear_pending();
            model.c.positional_in_step_retakes += 1;
            model.in_step_block_t_s = tb;
            continue;
        }
        model.in_step_block_t_s = f64::INFINITY;
        // Accept the full step.
        let (f, lin) = (&mut [&mut f0, &mut f1], &mut [&mut lin0, &mut lin1]);
        advance(
            &mut out, &mut model, config, &mut t, &mut y, &y1, f, lin, step, t1,
        )?;
        if !model.pending.is_empty() {
            model.apply_pending(t, &mut y, &mut f0, &mut lin0);
        }
        if let Some(k) = flip_at_end {
            model.event_and_update(k, t, &mut y, &mut f0, &mut lin0);
        }
        if hits_pos {
            process_positional(&mut model, t, &mut y);
            model.rhs(t, &y, &mut f0, Some(&mut lin0));
        }
        if model.state_idx.iter().any(|&i| !y[i].is_finite()) {
            return Err(DynamicsError::Integrator {
                t_s: t,
                reason: "non-finite state".into(),
            });
        }
        tau = tau_prop;
        if hits_end {
            break;
        }
    }
    // Final sample at T if the output grid ends there.
    let held_force_share = out.held_force_share();
    let ts = out.ts;
    let stats_start = out.stats_start;
    let momentum = momentum_check(cfg, &ts, 0, v0);
    let momentum_window = momentum_check(cfg, &ts, stats_start, v0);
    let mut counters = model.c.clone();
    counters.extrapolated_output_samples = out.extrapolated_samples;
    counters.max_particle_f_load_unweighted_n = out.max_particle_f_load_unweighted_n;
    counters.held_force_share = held_force_share;
    let mixture = (kinds.len() > 1 || !kinds[0].size.is_single()).then(|| {
        let mut count = vec![0usize; kinds.len()];
        for &k in &kind_of {
            count[k] += 1;
        }
        MixtureResult {
            kinds: kinds
                .iter()
                .enumerate()
                .map(|(i, k)| KindResult {
                    name: k.name.clone(),
                    fraction: k.fraction,
                    n_particles: count[i],
                    size_distribution: k.size.name().into(),
                    reference_size_m: k.reference_size_m,
                    drawn_sizes: SizeStats::of(&model.drawn_sizes_m[i]),
                })
                .collect(),
            fn_by_kind_n: out.fn_by_kind_n,
            particle_kind: kind_of.clone(),
        }
    });
    Ok(SimResult {
        config: cfg.clone(),
        timeseries: ts,
        histories: out.histories,
        mixture,
        counters,
        momentum,
        momentum_window,
        stats_start_index: stats_start,
        wall_time_s: wall.elapsed().as_secs_f64(),
    })
}

/// The model has no specimen–disc contact: a specimen that reaches the
/// disc (z2 ≤ 0) ends the run with an error instead of falling through it.
fn check_above_disc(t: f64, y: &[f64], config: &SimConfig) -> Result<(), DynamicsError> {
    if y[0] > 0.0 {
        return Ok(());
    }
    Err(DynamicsError::SpecimenOnDisc {
        t_s: t,
        z2_m: y[0],
        n_particles: config.n_particles,
        f_g_n: config.f_g_n,
    })
}

/// The step-size factor after a rejected step with error norm `e`.
fn reject_factor(method: Method, e: f64) -> f64 {
    if e.is_finite() {
        method.step_factor(e).min(1.0)
    } else {
        0.2
    }
}

/// Every contact or hold event of a particle without a pending flip in
/// the step `ends` (clearances `lin0`, `lin1` at its ends): (time, particle).
fn collect_events(
    model: &mut Model,
    ends: &StepEnds,
    lin0: &Linearisation,
    lin1: &Linearisation,
    events: &mut Vec<(f64, usize)>,
) {
    events.clear();
    for i in 0..model.listed.len() {
        let k = model.listed[i];
        if let Some(s) =
            model.first_event_in_step(k, ends, lin0.clearance_m[k], lin1.clearance_m[k])
        {
            events.push((ends.t0_s + s * ends.tau_s, k));
        }
    }
}

/// The earliest of `events` (the lowest particle index among equal times).
fn earliest(events: &[(f64, usize)]) -> Option<(f64, usize)> {
    events
        .iter()
        .copied()
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
}

/// The mutable buffers of a step (start and end linearisation, stages).
struct StepBuffers<'b> {
    f0: &'b mut Vec<f64>,
    lin0: &'b mut Linearisation,
    work: &'b mut StepWork,
    y1: &'b mut Vec<f64>,
    err: &'b mut Vec<f64>,
    f1: &'b mut Vec<f64>,
    lin1: &'b mut Linearisation,
}

impl StepBuffers<'_> {
    /// The ends of the trial step from (t0, y0) of size `tau_s` in the buffers.
    fn ends<'s>(&'s self, t0_s: f64, tau_s: f64, y0: &'s [f64]) -> StepEnds<'s> {
        StepEnds {
            t0_s,
            tau_s,
            y0,
            y1: self.y1,
            f0: self.f0,
            f1: self.f1,
        }
    }
}

/// Outcome of [`retake_in_step`].
enum Retake {
    /// The step with the flips inside it passed (error norm); the flips
    /// are pending, to be applied at its end.
    Accepted(f64),
    /// The retaken step failed its error test (error norm); nothing pending.
    Rejected(f64),
    /// A flip cannot stay inside the step; nothing pending, the step is to
    /// end at the earliest event.
    EndsAtEvent,
}

/// `EventSteps::InStep`: retakes the step (t, t1) with the contact flips
/// `events` (located on the accepted trial step in `bufs`) applied inside
/// it to their particles. Flips found on the retaken step are added and
/// the step retaken again, and so is the flip back of a particle whose
/// pending flip begins a spell shorter than the rest of the step (at most
/// four rounds). A held particle's release, an event at the step
/// start, any other flip back within the step or a positional event moved
/// into the step by a flip make the step end at the earliest event
/// instead (the exact scheme).
fn retake_in_step(
    model: &mut Model,
    t: f64,
    step: f64,
    t1: f64,
    y: &[f64],
    b: &mut StepBuffers,
    events: &mut Vec<(f64, usize)>,
) -> Retake {
    for _round in 0..4 {
        let start_tol = 1e-13 * (1.0 + t);
        if events
            .iter()
            .any(|&(te, k)| te - t <= start_tol || model.slots[k].st.motion == Motion::Held)
        {
            model.clear_pending();
            return Retake::EndsAtEvent;
        }
        {
            let ends = b.ends(t, step, y);
            for &(te, k) in events.iter() {
                if !model.set_pending(k, te.min(t1), &ends, t1) {
                    model.clear_pending();
                    return Retake::EndsAtEvent;
                }
            }
        }
        let e2 = model.trial_step(t, step, y, b.f0, b.lin0, b.work, b.y1, b.err);
        if !(e2 <= 1.0) {
            model.clear_pending();
            return Retake::Rejected(e2);
        }
        model.rhs(t1, b.y1, b.f1, Some(b.lin1));
        if model.pending_flips_back(b.lin1) {
            // A spell (rolling or carried) shorter than the rest of the
            // step: keep its flip back inside the step too, and retake.
            if !model.set_pending_backs(&b.ends(t, step, y), t1, b.lin1) {
                model.clear_pending();
                return Retake::EndsAtEvent;
            }
            events.clear();
            continue;
        }
        collect_events(model, &b.ends(t, step, y), b.lin0, b.lin1, events);
        if events.is_empty() {
            return Retake::Accepted(e2);
        }
    }
    model.clear_pending();
    Retake::EndsAtEvent
}

/// Samples the output times of the accepted step (t0, t1] and processes
/// the free re-entries and the entries and exits taken inside it at their
/// own times, in time order (a re-entry far from the footprint, and the
/// entry or exit of a particle that carries no force across it, change
/// nothing the step integrates, so only the sampled positions see them).
/// An entered particle is asleep.
#[allow(clippy::too_many_arguments)]
fn sample_step(
    out: &mut Outputs,
    model: &mut Model,
    t0: f64,
    y: &mut [f64],
    y1: &[f64],
    f0: &[f64],
    f1: &[f64],
    step: f64,
    t1: f64,
) {
    while let Some((tr, k, footprint)) = model.pop_free_due(t1) {
        out.sample(model, t0, y, y1, f0, f1, step, tr);
        let enters = model.slots[k].next_kind == PosEvent::Enter;
        let transit = model.end_transit(k);
        model.positional_event(k, tr, y);
        if footprint {
            model.c.positional_in_step += 1;
            if transit {
                model.c.positional_transits += 1;
            } else if enters {
                model.enter_asleep(k);
            }
        }
    }
    out.sample(model, t0, y, y1, f0, f1, step, t1);
}

/// Whether every re-entry happens far from the footprint: the sector's
/// end line (θ = θ_max, r_min ≤ ρ ≤ r_max) does not touch the footprint
/// rectangle, and its start line (θ = θ_min) lies so far from it that a
/// particle needs longer than `min_time_s` to reach it (it moves at most
/// ω_L·r_max). Then a re-entry changes nothing under the specimen, and
/// the entry that follows it falls after the step that contains it.
fn reentries_far_from_footprint(tri: &Tribometer, sector: &Sector, min_time_s: f64) -> bool {
    let line = |theta: f64| {
        (
            tri.position_m(sector.r_min_m, theta),
            tri.position_m(sector.r_max_m, theta),
        )
    };
    let (a, b) = line(sector.theta_max_rad);
    if segment_rectangle_distance_m(a, b, tri.half_x_m, tri.half_y_m) <= 1e-9 {
        return false;
    }
    let (a, b) = line(sector.theta_min_rad);
    let d = segment_rectangle_distance_m(a, b, tri.half_x_m, tri.half_y_m);
    d > 2.0 * min_time_s * tri.omega_l_rad_per_s * sector.r_max_m
}

/// Distance from the segment a–b to the rectangle |x| ≤ hx, |y| ≤ hy
/// (0 when they meet), m. Between disjoint convex polygons the distance is
/// attained at a vertex of one of them.
fn segment_rectangle_distance_m(a: [f64; 2], b: [f64; 2], hx: f64, hy: f64) -> f64 {
    // Liang–Barsky clipping of a + s·(b − a), s ∈ [0, 1].
    let d = [b[0] - a[0], b[1] - a[1]];
    let (mut s0, mut s1) = (0.0_f64, 1.0_f64);
    let mut meets = true;
    for (p, q) in [
        (-d[0], a[0] + hx),
        (d[0], hx - a[0]),
        (-d[1], a[1] + hy),
        (d[1], hy - a[1]),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                meets = false;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                s0 = s0.max(r);
            } else {
                s1 = s1.min(r);
            }
        }
    }
    if meets && s0 <= s1 {
        return 0.0;
    }
    let to_rect = |p: [f64; 2]| {
        let dx = (p[0].abs() - hx).max(0.0);
        let dy = (p[1].abs() - hy).max(0.0);
        dx.hypot(dy)
    };
    let to_segment = |p: [f64; 2]| {
        let l2 = d[0] * d[0] + d[1] * d[1];
        let s = if l2 > 0.0 {
            (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (p[0] - a[0] - s * d[0]).hypot(p[1] - a[1] - s * d[1])
    };
    let corners = [[hx, hy], [-hx, hy], [hx, -hy], [-hx, -hy]];
    corners
        .into_iter()
        .map(to_segment)
        .chain([to_rect(a), to_rect(b)])
        .fold(f64::INFINITY, f64::min)
}

/// Accepts the trial step from (t, y) of size `step` ending at t1 with the
/// state `y1` (`f[1]`, `lin[1]` evaluated there): samples it (processing
/// the events inside it), counts it and moves t, y, `f[0]`, `lin[0]` to
/// its end.
#[allow(clippy::too_many_arguments)]
fn advance(
    out: &mut Outputs,
    model: &mut Model,
    config: &SimConfig,
    t: &mut f64,
    y: &mut [f64],
    y1: &[f64],
    f: &mut [&mut Vec<f64>; 2],
    lin: &mut [&mut Linearisation; 2],
    step: f64,
    t1: f64,
) -> Result<(), DynamicsError> {
    sample_step(out, model, *t, y, y1, f[0], f[1], step, t1);
    model.c.steps_accepted += 1;
    model.c.footprint_particle_steps += (model.active.len() + model.held.len()) as u64;
    model.c.min_step_s = model.c.min_step_s.min(step);
    model.c.max_step_s = model.c.max_step_s.max(step);
    *t = t1;
    copy_listed(&model.state_idx, y1, y);
    check_above_disc(*t, y, config)?;
    let [f0, f1] = f;
    std::mem::swap(*f0, *f1);
    let [lin0, lin1] = lin;
    std::mem::swap(*lin0, *lin1);
    Ok(())
}

/// `dst[i] = src[i]` for the state components a step works on.
fn copy_listed(idx: &[usize], src: &[f64], dst: &mut [f64]) {
    for &i in idx {
        dst[i] = src[i];
    }
}

fn process_positional(model: &mut Model, t: f64, y: &mut [f64]) {
    // Process every particle whose event is due (several may coincide), in
    // rounds of increasing k; an event that falls due again at t (entry and
    // exit at one instant) waits for the next round.
    let mut due = Vec::new();
    for _ in 0..4 {
        model.pop_due(t + 1e-13 * (1.0 + t), &mut due);
        if due.is_empty() {
            break;
        }
        for &k in &due {
            model.positional_event(k, t, y);
        }
    }
}

/// Max-norm of the error scaled by the tolerances (Q is excluded: its error
/// is m2 times the ż2 error by the conserved linear invariant).
fn error_norm(model: &Model, y0: &[f64], y1: &[f64], err: &[f64], rtol: f64) -> f64 {
    let mut e: f64 = 0.0;
    let sc_z = rtol * SCALE_Z2_M;
    let sc_v = rtol * SCALE_V_M_PER_S;
    e = e.max(err[0].abs() / sc_z).max(err[1].abs() / sc_v);
    let sc_p = rtol * SCALE_PHI_RAD;
    // Only an awake particle can roll (an asleep one is carried), so the
    // awake list holds every rolling angle the step integrates.
    for &k in &model.awake {
        if model.slots[k].st.motion == Motion::Rolling && model.slots[k].pending.is_none() {
            let s = sc_p * (1.0 + y0[3 + k].abs().max(y1[3 + k].abs()));
            e = e.max(err[3 + k].abs() / s);
        }
    }
    if !e.is_finite() || model.state_idx.iter().any(|&i| !y1[i].is_finite()) {
        return f64::INFINITY;
    }
    e
}

fn momentum_check(cfg: &SimConfig, ts: &TimeSeries, i0: usize, _v0: f64) -> MomentumCheck {
    let last = ts.t_s.len() - 1;
    let i0 = i0.min(last.saturating_sub(1));
    let dt = ts.t_s[last] - ts.t_s[i0];
    let m2 = cfg.mass_m2_kg();
    let fg_plus = cfg.f_g_n + m2 * (ts.h0dot_m_per_s[last] - ts.h0dot_m_per_s[i0]) / dt;
    let mean_fn = (ts.impulse_n_s[last] - ts.impulse_n_s[i0]) / dt;
    MomentumCheck {
        t_start_s: ts.t_s[i0],
        t_end_s: ts.t_s[last],
        fg_plus_inertia_n: fg_plus,
        mean_fn_quadrature_n: mean_fn,
        relative_error: (fg_plus - mean_fn).abs() / cfg.f_g_n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq2_weight_limits() {
        assert_eq!(load_weight_eq2(0.0, 0.1).0, 0.5);
        assert!((load_weight_eq2(-1e6, 0.1).0 - 1.0).abs() < 1e-9);
        assert!(load_weight_eq2(1e6, 0.1).0 < 1e-9);
        assert_eq!(load_weight_eq2(0.0, 0.0), (0.5, 0.0));
        assert!((load_weight_eq2(-0.3, 0.0).0 - 1.0).abs() < 1e-15);
        // Derivative by finite differences.
        let (v, s) = (0.013, 0.08);
        let d = (load_weight_eq2(v + 1e-7, s).0 - load_weight_eq2(v - 1e-7, s).0) / 2e-7;
        assert!((d - load_weight_eq2(v, s).1).abs() < 1e-6);
    }

    /// A retake with flips inside the step reuses the stage terms of the
    /// particles without a flip (`model::StageTerms`): the run is the one
    /// with every stage evaluated in full, number for number, with fewer
    /// particle force evaluations (both methods).
    #[test]
    fn kept_stage_terms_reproduce_full_stages_bit_for_bit() {
        let lib = crate::curves::analytic::ellipsoid_library(
            0.35e-3,
            0.53e-3,
            0.82e-3,
            &crate::curves::analytic::default_force_grid_n(),
        )
        .unwrap();
        let table = CurveTable::new(&lib, "analytic ellipsoid").unwrap();
        for method in [Method::Ros2, Method::Ros34pw2] {
            let mut cfg = SimConfig {
                n_particles: 200,
                travel_m: 0.03,
                h0_initial_m: 1.2e-3,
                event_steps: EventSteps::InStep,
                method,
                ..Default::default()
            };
            cfg.effects.particle_histories = false;
            let kept = simulate(&cfg, &table).unwrap();
            model::FULL_STAGES.with(|f| f.set(true));
            let full = simulate(&cfg, &table);
            model::FULL_STAGES.with(|f| f.set(false));
            let full = full.unwrap();
            let (a, b) = (&kept.counters, &full.counters);
            assert!(a.flips_in_step > 100, "{method:?}: {a:?}");
            assert!(
                a.particle_force_evaluations < b.particle_force_evaluations,
                "{method:?}: {} vs {}",
                a.particle_force_evaluations,
                b.particle_force_evaluations
            );
            let cost_free = |c: &Counters| Counters {
                particle_force_evaluations: 0,
                grain_force_evaluations: 0,
                loaded_force_evaluations: 0,
                extrapolated_evaluations: 0,
                ..c.clone()
            };
            assert_eq!(cost_free(a), cost_free(b), "{method:?}");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let (ta, tb) = (&kept.timeseries, &full.timeseries);
            assert_eq!(bits(&ta.h0_m), bits(&tb.h0_m));
            assert_eq!(bits(&ta.fn_n), bits(&tb.fn_n));
            assert_eq!(bits(&ta.impulse_n_s), bits(&tb.impulse_n_s));
            assert_eq!(ta.n_loaded, tb.n_loaded);
        }
    }

    #[test]
    fn segment_rectangle_distance_cases() {
        let (hx, hy) = (2.0, 1.0);
        let d = |a: [f64; 2], b: [f64; 2]| segment_rectangle_distance_m(a, b, hx, hy);
        // Crossing, inside, touching: 0.
        assert_eq!(d([-5.0, 0.3], [5.0, -0.2]), 0.0);
        assert_eq!(d([0.1, 0.1], [0.5, -0.4]), 0.0);
        assert_eq!(d([2.0, -3.0], [2.0, 3.0]), 0.0);
        // Parallel to an edge, above it: the offset.
        assert!((d([-3.0, 1.5], [3.0, 1.5]) - 0.5).abs() < 1e-15);
        // Beyond a corner: the distance to the corner (3-4-5).
        assert!((d([hx + 3.0, hy + 4.0], [hx + 3.0, hy + 10.0]) - 5.0).abs() < 1e-12);
        // Passing a corner diagonally: the corner's distance to the segment.
        let e = d([hx + 1.0, hy - 1.0], [hx - 1.0, hy + 1.0 + 2.0]);
        assert!(e > 0.0 && e < 1.0, "{e}");
        let e2 = d([hx + 2.0, hy], [hx, hy + 2.0]);
        assert!((e2 - 2.0_f64.sqrt()).abs() < 1e-12, "{e2}");
    }

    #[test]
    fn default_sector_reentries_are_far_from_the_footprint() {
        // Test 1's sector ends beyond the footprint on both sides, so its
        // re-entries can be processed inside a step; a sector whose end
        // line crosses the footprint cannot.
        let cfg = SimConfig::default();
        let tri = Tribometer::new(&cfg);
        let sector = |t0: f64, t1: f64| Sector {
            r_min_m: cfg.sector_r_min_m,
            r_max_m: cfg.sector_r_max_m,
            theta_min_rad: t0,
            theta_max_rad: t1,
        };
        let h_max = 1e-4 / (cfg.omega_l_rad_per_s() * cfg.sector_r_max_m);
        let s = sector(cfg.sector_theta_min_rad, cfg.sector_theta_max_rad);
        println!(
            "end line {:.4e} m, start line {:.4e} m from the footprint",
            segment_rectangle_distance_m(
                tri.position_m(s.r_min_m, s.theta_max_rad),
                tri.position_m(s.r_max_m, s.theta_max_rad),
                tri.half_x_m,
                tri.half_y_m
            ),
            segment_rectangle_distance_m(
                tri.position_m(s.r_min_m, s.theta_min_rad),
                tri.position_m(s.r_max_m, s.theta_min_rad),
                tri.half_x_m,
                tri.half_y_m
            )
        );
        assert!(reentries_far_from_footprint(&tri, &s, h_max));
        // The line θ = 0 runs through the specimen centre (the disc
        // centre is at (−0.1 m, 0), the specimen at the origin).
        let crossing = sector(cfg.sector_theta_min_rad, 0.0);
        assert!(!reentries_far_from_footprint(&tri, &crossing, h_max));
    }
}
