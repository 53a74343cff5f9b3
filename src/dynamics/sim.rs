//! The event-driven simulation of SPEC §2 (see the module docs of
//! [`crate::dynamics`] for the scheme). Entry point: [`simulate`].

// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::config::{InitialParticle, SimConfig};
use super::integrator::{hermite, ros2_step, Ros2Work, StructuredJacobian};
use super::particles::{
    draw_rotation, sample_radius_eq4, sample_theta_eq4, Motion, ParticleState, Sector,
};
use super::tribometer::{EntryEdge, Tribometer};
use super::DynamicsError;
use crate::curves::eval::{CurveTable, Weights};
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
/// Why a band: where a carried particle is being closed on (clearance
/// falling) while rolling would lower it faster than the gap closes
/// (clearance rising), SPEC §2.3's rule λ = 0.5 ⇔ loaded has no classical
/// solution: the exact (Filippov) motion slides along clearance = 0 with
/// zero force, and any switching rule chatters there. This happens all the
/// time in test 1 (with a 2 nm band, six million onsets in 0.5 m of
/// travel; the count scales as 1/B). A fixed band bounds the chatter at
/// amplitude B, whose time fractions approach the Filippov motion as
/// B → 0. The band is a model constant, independent of the tolerance.
///
/// Why 2 µm: the band only decides the motion type of a particle that
/// carries no force (its clearance is in [0, B]); it must be small against
/// the elastic–plastic approach Δz1 + Δz2 of a particle at the loads that
/// matter. On the analytic ellipsoid of the tests (semi-axes 1.06, 1.6,
/// 2.45 mm) the approach is 0.4–0.7 µm at 1 N, 1.8–4.3 µm at 10 N and
/// 3.9–11 µm at 30 N; on the FE example particle (results/example-particle)
/// the median approach is 3.0 µm at 5 N and 5.9 µm at 10 N. Test 1 carries
/// F_g = 300 N on a handful of loaded particles, i.e. tens of N each, so
/// B = 2 µm is the approach at 1–3 % of F_g and a fraction of that at the
/// mean particle load. Measured on test 1 at rtol 1e-5, 72 seeds, against
/// B = 0.6 µm (seed-scatter of the 72-seed means: 0.44 % for the F_N
/// std, 0.42 % p99, 0.49 % h0 std, 0.48 % ḣ0 std): B = 1, 2, 4 µm change
/// every statistic by ≤ 0.25, 0.29, 0.47 % (≤ 1.2 standard errors of the
/// paired difference); flips per run 50 k, 31 k, 16 k, 8 k for B = 0.6,
/// 1, 2, 4 µm, and the run's CPU time (test 1, `cargo bench --bench
/// dynamics`) ≈ 0.38, 0.31, 0.29, 0.26 s measured back to back. 2 µm is
/// the smallest of these that meets issue 5's 0.3 s. The earlier rule
/// (threshold doubled at every flip) let the band grow without bound
/// through a particle's passage, to 0.1 mm, and biased the standard
/// deviations of F_N and ḣ0 low by 10 % and that of h0 by 6 %.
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
    /// Particle force evaluations (particles under the footprint, per rhs evaluation).
    pub particle_force_evaluations: u64,
    /// Contact onsets (λ: 0 → 0.5).
    pub contact_onsets: u64,
    /// Contact releases (λ: 0.5 → 0).
    pub contact_releases: u64,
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
    /// Orientation redraws at t = 0 for particles taller than the initial gap.
    pub initial_overlap_redraws: u64,
    /// Particles held at the inlet edge.
    pub inlet_holds: u64,
    /// Held particles released.
    pub inlet_releases: u64,
    /// Force evaluations beyond the last library point (all rhs evaluations).
    pub extrapolated_evaluations: u64,
    /// Output samples (particle, time) whose force or Δz2 lay beyond the library.
    pub extrapolated_output_samples: u64,
    /// Largest particle loading force seen at an output time, N.
    pub max_particle_force_n: f64,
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

/// The momentum balance check of SPEC §2.2.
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

#[derive(Debug, Clone, Copy, PartialEq)]
enum PosEvent {
    Enter,
    Exit,
    Reentry,
    None,
}

struct Slot {
    st: ParticleState,
    /// Weights while not rolling (r constant).
    w: Weights,
    /// h*(0) while not rolling, m.
    h0_m: f64,
    next_kind: PosEvent,
    /// Index of the next footprint interval to enter.
    next_interval: usize,
    /// The interval the particle is in (or held at).
    current: Option<usize>,
}

/// Result of one particle's force evaluation.
#[derive(Clone, Copy, Default)]
struct PForce {
    f_n: f64,
    f_load_n: f64,
    df_dz: f64,
    df_dv: f64,
    phi_dot: f64,
    dphi_dz: f64,
    extrapolated: bool,
    /// h_local − h*(0), m.
    clearance_m: f64,
}

/// What an end-of-step evaluation records besides f: the Jacobian of the
/// next step and each active or held particle's event clearance
/// `h_local − h*(0)` (m), the endpoint values of the event functions.
#[derive(Debug, Clone)]
struct Linearisation {
    jac: StructuredJacobian,
    clearance_m: Vec<f64>,
}

impl Linearisation {
    fn new(n: usize) -> Self {
        Linearisation {
            jac: StructuredJacobian {
                dphi_dz: vec![0.0; n],
                ..Default::default()
            },
            clearance_m: vec![0.0; n],
        }
    }
}

struct Model<'a> {
    cfg: &'a SimConfig,
    tri: Tribometer,
    table: &'a CurveTable,
    sector: Sector,
    m2: f64,
    g: f64,
    omega_l: f64,
    slots: Vec<Slot>,
    active: Vec<usize>,
    held: Vec<usize>,
    c: Counters,
}

impl<'a> Model<'a> {
    fn n(&self) -> usize {
        self.slots.len()
    }

    fn rebuild_lists(&mut self) {
        self.active.clear();
        self.held.clear();
        for (k, s) in self.slots.iter().enumerate() {
            if s.st.motion == Motion::Held {
                self.held.push(k);
            } else if s.st.in_footprint {
                self.active.push(k);
            }
        }
    }

    /// Force of active or held particle k at time t (Eq. 2 weighting, §1.4
    /// inversion). A held particle sits at the inlet edge: its gap is
    /// `h_edge = z2 + full chamfer rise` (the same number as its release
    /// test in [`Self::event_state`]), so its force is continuous at release.
    #[inline]
    fn particle_force(&mut self, k: usize, t: f64, z2: f64, v: f64, phi: f64) -> PForce {
        let slot = &mut self.slots[k];
        let st = &mut slot.st;
        let h = if st.motion == Motion::Held {
            z2 + self.tri.full_rise_m()
        } else {
            let theta = st.theta_rad(t);
            let (s, _c) = theta.sin_cos();
            let y = self.tri.y_c_m + st.rho_m * s;
            z2 + self.tri.chamfer_rise_m(y)
        };
        let rolling = st.motion == Motion::Rolling;
        let curve = if rolling {
            let r = st.r_body(phi);
            self.table.curve_at(&r, &mut st.facet_hint)
        } else {
            self.table.interpolated(slot.w)
        };
        let h0 = curve.h0_m();
        let mut out = PForce {
            clearance_m: h - h0,
            ..Default::default()
        };
        let speed1 = self.omega_l * st.rho_m;
        if rolling {
            out.phi_dot = speed1 / h;
            out.dphi_dz = -speed1 / (h * h);
        }
        if h < h0 {
            let fl = curve.force_load_n(h, &mut st.segment_hint);
            let (q, dq) = if self.cfg.effects.load_unload_weighting {
                load_weight_eq2(v, speed1)
            } else {
                (1.0, 0.0)
            };
            out.f_load_n = fl.force_n;
            out.f_n = q * fl.force_n;
            out.df_dz = q * fl.dforce_dgap_n_per_m;
            out.df_dv = fl.force_n * dq;
            out.extrapolated = fl.extrapolated;
        }
        out
    }

    /// Right-hand side of Eq. 3 (+ Q and rolling angles); fills the
    /// Jacobian and the event clearances of `lin` when given.
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64], mut lin: Option<&mut Linearisation>) {
        self.c.rhs_evaluations += 1;
        let (z2, v) = (y[0], y[1]);
        for d in dy[3..].iter_mut() {
            *d = 0.0;
        }
        if let Some(l) = lin.as_deref_mut() {
            for d in l.jac.dphi_dz.iter_mut() {
                *d = 0.0;
            }
        }
        let (mut f_n, mut a, mut b) = (0.0, 0.0, 0.0);
        let n_active = self.active.len();
        for i in 0..n_active + self.held.len() {
            // Held particles carry load too (module docs, "inlet hold").
            let k = if i < n_active {
                self.active[i]
            } else {
                self.held[i - n_active]
            };
            let p = self.particle_force(k, t, z2, v, y[3 + k]);
            self.c.particle_force_evaluations += 1;
            if p.extrapolated {
                self.c.extrapolated_evaluations += 1;
            }
            f_n += p.f_n;
            a += p.df_dz;
            b += p.df_dv;
            dy[3 + k] = p.phi_dot;
            if let Some(l) = lin.as_deref_mut() {
                l.jac.dphi_dz[k] = p.dphi_dz;
                l.clearance_m[k] = p.clearance_m;
            }
        }
        let (zdot, vdot) = equation_of_motion_eq3(v, f_n, self.m2, self.g);
        dy[0] = zdot;
        dy[1] = vdot;
        dy[2] = f_n;
        if let Some(Linearisation { jac: j, .. }) = lin {
            j.dacc_dz_per_s2 = a / self.m2;
            j.dacc_dv_per_s = b / self.m2;
            j.mass_kg = self.m2;
        }
    }

    /// Event function of particle k and whether it has fired:
    /// active carried: onset when clearance < −hysteresis; rolling: release
    /// when clearance > hysteresis; held: release when the inlet-edge gap ≥ h*(0).
    fn event_state(&mut self, k: usize, t: f64, z2: f64, phi: f64) -> (f64, bool) {
        let motion = self.slots[k].st.motion;
        match motion {
            Motion::Held => {
                let c = z2 + self.tri.full_rise_m() - self.slots[k].h0_m;
                (c, c >= 0.0)
            }
            _ => {
                if !self.cfg.effects.rolling {
                    return (0.0, false);
                }
                let p = self.particle_force(k, t, z2, 0.0, phi);
                let hyst = self.slots[k].st.hysteresis_m;
                match motion {
                    Motion::Carried => (p.clearance_m, p.clearance_m < -hyst),
                    _ => (p.clearance_m, p.clearance_m > hyst),
                }
            }
        }
    }

    /// Schedules particle k's next positional event from time t.
    fn schedule(&mut self, k: usize, t: f64) {
        let theta_max = self.sector.theta_max_rad;
        let s = &mut self.slots[k];
        let w = s.st.omega_pos_rad_per_s;
        if w <= 0.0 {
            s.next_kind = PosEvent::None;
            s.st.next_event_t_s = f64::INFINITY;
            return;
        }
        let theta = s.st.theta_rad(t);
        let (mut target, mut kind) = (theta_max, PosEvent::Reentry);
        if let Some(i) = s.current {
            if s.st.intervals[i].theta_out_rad < target {
                target = s.st.intervals[i].theta_out_rad;
                kind = PosEvent::Exit;
            }
        } else if let Some(iv) = s.st.intervals.get(s.next_interval) {
            if iv.theta_in_rad < target {
                target = iv.theta_in_rad;
                kind = PosEvent::Enter;
            }
        }
        s.next_kind = kind;
        s.st.next_event_t_s = t + ((target - theta) / w).max(0.0);
    }

    /// Re-anchors particle k at time t (folds the rolling angle into the
    /// anchor rotation), so that its motion type or speed can change.
    fn reanchor(&mut self, k: usize, t: f64, y: &mut [f64], theta_exact: Option<f64>) {
        let s = &mut self.slots[k];
        let phi = y[3 + k];
        let rot = s.st.rotation(t, phi);
        let theta = theta_exact.unwrap_or_else(|| s.st.theta_rad(t));
        s.st.rot_anchor = rot;
        s.st.theta_anchor_rad = theta;
        s.st.t_anchor_s = t;
        y[3 + k] = 0.0;
    }

    fn set_motion(&mut self, k: usize, motion: Motion) {
        let omega = match motion {
            Motion::Carried => self.omega_l,
            Motion::Rolling => 0.5 * self.omega_l,
            Motion::Held => 0.0,
        };
        let s = &mut self.slots[k];
        s.st.motion = motion;
        s.st.omega_pos_rad_per_s = omega;
        s.st.hysteresis_m = switch_threshold_m(motion);
        if motion != Motion::Rolling {
            let r = s.st.r_body(0.0);
            s.w = self.table.weights(&r, &mut s.st.facet_hint);
            s.h0_m = self.table.interpolated(s.w).h0_m();
        }
    }

    /// Flips the contact state of active particle k at time t; returns
    /// its force evaluation under the new motion type at (t, y).
    fn flip_contact(&mut self, k: usize, t: f64, y: &mut [f64]) -> PForce {
        self.reanchor(k, t, y, None);
        let to = if self.slots[k].st.motion == Motion::Carried {
            self.c.contact_onsets += 1;
            self.c.first_contact_t_s.get_or_insert(t);
            Motion::Rolling
        } else {
            self.c.contact_releases += 1;
            Motion::Carried
        };
        self.set_motion(k, to);
        let p = self.particle_force(k, t, y[0], y[1], 0.0);
        // Clearance on the wrong side for the new motion type (the
        // retaken step ends a local error away from the interpolant's root).
        let wrong_m = if to == Motion::Rolling {
            p.clearance_m.max(0.0)
        } else {
            (-p.clearance_m).max(0.0)
        };
        self.slots[k].st.hysteresis_m = switch_threshold_m(to) + 2.0 * wrong_m;
        self.schedule(k, t);
        p
    }

    /// Releases held particle k at time t.
    fn release_held(&mut self, k: usize, t: f64, y: &mut [f64]) {
        self.reanchor(k, t, y, None);
        self.set_motion(k, Motion::Carried);
        self.slots[k].st.in_footprint = true;
        self.c.inlet_releases += 1;
        self.schedule(k, t);
    }

    /// Processes particle k's scheduled positional event at time t.
    fn positional_event(&mut self, k: usize, t: f64, y: &mut [f64]) {
        let kind = self.slots[k].next_kind;
        match kind {
            PosEvent::None => {}
            PosEvent::Enter => {
                let i = self.slots[k].next_interval;
                let iv = self.slots[k].st.intervals[i];
                self.reanchor(k, t, y, Some(iv.theta_in_rad));
                let s = &mut self.slots[k];
                s.current = Some(i);
                s.next_interval = i + 1;
                let h0 = s.h0_m;
                let [_, ye] = self.tri.position_m(s.st.rho_m, iv.theta_in_rad);
                if iv.entry == EntryEdge::Inlet
                    && self.cfg.effects.inlet_restraint
                    && h0 > y[0] + self.tri.full_rise_m()
                {
                    self.set_motion(k, Motion::Held);
                    self.slots[k].st.in_footprint = false;
                    self.c.inlet_holds += 1;
                    // Held = squeezed at the edge = loaded (module docs).
                    self.c.first_contact_t_s.get_or_insert(t);
                } else {
                    self.slots[k].st.in_footprint = true;
                    self.c.footprint_entries += 1;
                    let gap = y[0] + self.tri.chamfer_rise_m(ye);
                    if gap < h0 {
                        self.c.loaded_side_entries += 1;
                        if self.cfg.effects.rolling {
                            self.set_motion(k, Motion::Rolling);
                            self.c.contact_onsets += 1;
                        }
                    }
                }
            }
            PosEvent::Exit => {
                let i = self.slots[k]
                    .current
                    .expect("exit scheduled inside an interval");
                let theta_out = self.slots[k].st.intervals[i].theta_out_rad;
                let p = self.particle_force(k, t, y[0], y[1], y[3 + k]);
                if p.f_load_n > 0.0 {
                    self.c.loaded_exits += 1;
                }
                self.reanchor(k, t, y, Some(theta_out));
                if self.slots[k].st.motion == Motion::Rolling {
                    self.c.contact_releases += 1;
                }
                self.set_motion(k, Motion::Carried);
                let s = &mut self.slots[k];
                s.current = None;
                s.st.in_footprint = false;
                self.c.footprint_exits += 1;
            }
            PosEvent::Reentry => {
                self.reanchor(k, t, y, Some(self.sector.theta_max_rad));
                let dtheta = self.sector.theta_max_rad - self.sector.theta_min_rad;
                let sector = self.sector;
                let s = &mut self.slots[k];
                s.st.theta_anchor_rad -= dtheta;
                if self.cfg.effects.reentry_redraw {
                    let xi1: f64 = s.st.rng.random();
                    s.st.rho_m = sample_radius_eq4(&sector, xi1);
                    s.st.rot_anchor = draw_rotation(&mut s.st.rng);
                    s.st.intervals = self.tri.footprint_intervals(s.st.rho_m);
                }
                self.c.reentries += 1;
                self.set_motion(k, Motion::Carried);
                self.locate(k, t);
                if self.slots[k].st.in_footprint {
                    // A sector that starts under the footprint (unusual geometry).
                    let p = self.particle_force(k, t, y[0], y[1], 0.0);
                    if p.clearance_m < 0.0 && self.cfg.effects.rolling {
                        self.set_motion(k, Motion::Rolling);
                        self.c.contact_onsets += 1;
                    }
                }
            }
        }
        self.schedule(k, t);
    }

    /// Sets in_footprint / current / next_interval from θ(t).
    fn locate(&mut self, k: usize, t: f64) {
        let s = &mut self.slots[k];
        let theta = s.st.theta_rad(t);
        s.current = None;
        s.st.in_footprint = false;
        s.next_interval = s.st.intervals.len();
        for (i, iv) in s.st.intervals.iter().enumerate() {
            if theta >= iv.theta_in_rad && theta < iv.theta_out_rad {
                s.current = Some(i);
                s.st.in_footprint = true;
                s.next_interval = i + 1;
                break;
            }
            if iv.theta_in_rad > theta {
                s.next_interval = i;
                break;
            }
        }
    }
}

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

/// Runs the dynamics model (SPEC §2) with `config` on the curve table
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
    let wall = std::time::Instant::now();
    let cfg = config;
    let tri = Tribometer::new(cfg);
    let sector = Sector {
        r_min_m: cfg.sector_r_min_m,
        r_max_m: cfg.sector_r_max_m,
        theta_min_rad: cfg.sector_theta_min_rad,
        theta_max_rad: cfg.sector_theta_max_rad,
    };
    let n = cfg.n_particles;
    let mut model = Model {
        cfg,
        tri,
        table,
        sector,
        m2: cfg.mass_m2_kg(),
        g: cfg.gravity_m_per_s2,
        omega_l: cfg.omega_l_rad_per_s(),
        slots: Vec::with_capacity(n),
        active: Vec::with_capacity(n),
        held: Vec::with_capacity(n),
        c: Counters {
            min_step_s: f64::INFINITY,
            ..Default::default()
        },
    };
    let mut y = vec![0.0; 3 + n];
    y[0] = cfg.h0_initial_m;
    y[1] = cfg.h0dot_initial_m_per_s;

    // Initial particles (Eq. 4), with the initial-overlap redraw.
    for k in 0..n {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        rng.set_stream(k as u64);
        let mut rho = sample_radius_eq4(&sector, rng.random());
        let mut theta = sample_theta_eq4(&sector, rng.random());
        let mut rot = draw_rotation(&mut rng);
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
            w: [(0, 1.0), (0, 0.0), (0, 0.0)],
            h0_m: 0.0,
            next_kind: PosEvent::None,
            next_interval: 0,
            current: None,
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
                            h_min_m: table_min_h0(table),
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
    let h_max = cfg
        .max_step_s
        .unwrap_or(1e-4 / (model.omega_l * cfg.sector_r_max_m));
    let dim = 3 + n;
    // lin0: Jacobian and event clearances at the step start (t, y);
    // lin1: at the step end.
    let mut lin0 = Linearisation::new(n);
    let mut lin1 = Linearisation::new(n);
    let mut f0 = vec![0.0; dim];
    let mut f1 = vec![0.0; dim];
    let mut y1 = vec![0.0; dim];
    let mut err = vec![0.0; dim];
    let mut work = Ros2Work::new(dim);
    let mut t = 0.0_f64;
    model.rhs(t, &y, &mut f0, Some(&mut lin0));

    let n_out = (t_end / cfg.output_dt_s).floor() as usize + 1;
    let mut out = Outputs::new(cfg, n_out);
    out.sample(&mut model, 0.0, &y, &y, &f0, &f0, 0.0, 0.0);

    let mut tau = (1e-6_f64).min(h_max);
    let mut flagged: Vec<usize> = Vec::with_capacity(n);
    let v0 = y[1];
    while t < t_end {
        // Next scheduled positional event.
        let t_pos = model
            .slots
            .iter()
            .map(|s| s.st.next_event_t_s)
            .fold(f64::INFINITY, f64::min);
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
        let e = model.trial_step(t, step, &y, &f0, &lin0.jac, &mut work, &mut y1, &mut err);
        if !(e <= 1.0) {
            model.c.steps_rejected += 1;
            let fac = if e.is_finite() {
                (0.9 / e.sqrt()).clamp(0.2, 1.0)
            } else {
                0.2
            };
            tau = step * fac;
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
        // Contact / hold events inside the step: the earliest one.
        flagged.clear();
        flagged.extend(model.active.iter().chain(model.held.iter()).copied());
        let mut first: Option<(f64, usize)> = None;
        {
            let ends = StepEnds {
                t0_s: t,
                tau_s: step,
                y0: &y,
                y1: &y1,
                f0: &f0,
                f1: &f1,
            };
            for &k in &flagged {
                let Some(s) =
                    model.first_event_in_step(k, &ends, lin0.clearance_m[k], lin1.clearance_m[k])
                else {
                    continue;
                };
                let te = t + s * step;
                if first.is_none_or(|(tf, _)| te < tf) {
                    first = Some((te, k));
                }
            }
        }
        let tau_prop = step * (0.9 / e.max(1e-10).sqrt()).clamp(0.2, 5.0);
        if let Some((te, k)) = first {
            if te - t <= 1e-13 * (1.0 + t) {
                // Fires at the start of the step: flip now, no step.
                model.event_and_update(k, t, &mut y, &mut f0, &mut lin0);
                continue;
            }
            if te < t1 - 1e-13 * (1.0 + t) {
                // Retake the step up to the event.
                let s2 = te - t;
                let e2 = model.trial_step(t, s2, &y, &f0, &lin0.jac, &mut work, &mut y1, &mut err);
                if !(e2 <= 1.0) {
                    model.c.steps_rejected += 1;
                    tau = 0.5 * s2;
                    continue;
                }
                model.rhs(te, &y1, &mut f1, Some(&mut lin1));
                model.c.steps_to_events += 1;
                out.sample(&mut model, t, &y, &y1, &f0, &f1, s2, te);
                accept(&mut model, s2);
                t = te;
                y.copy_from_slice(&y1);
                std::mem::swap(&mut f0, &mut f1);
                std::mem::swap(&mut lin0, &mut lin1);
                model.event_and_update(k, t, &mut y, &mut f0, &mut lin0);
                tau = tau_prop.max(s2);
                continue;
            }
        }
        // Accept the full step.
        out.sample(&mut model, t, &y, &y1, &f0, &f1, step, t1);
        accept(&mut model, step);
        t = t1;
        y.copy_from_slice(&y1);
        std::mem::swap(&mut f0, &mut f1);
        std::mem::swap(&mut lin0, &mut lin1);
        if let Some((_, k)) = first {
            model.event_and_update(k, t, &mut y, &mut f0, &mut lin0);
        }
        if hits_pos {
            process_positional(&mut model, t, &mut y);
            model.rebuild_lists();
            model.rhs(t, &y, &mut f0, Some(&mut lin0));
        }
        if y.iter().any(|x| !x.is_finite()) {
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
    let ts = out.ts;
    let stats_start = out.stats_start;
    let momentum = momentum_check(cfg, &ts, 0, v0);
    let momentum_window = momentum_check(cfg, &ts, stats_start, v0);
    let mut counters = model.c.clone();
    counters.extrapolated_output_samples = out.extrapolated_samples;
    counters.max_particle_force_n = out.max_particle_force_n;
    Ok(SimResult {
        config: cfg.clone(),
        timeseries: ts,
        histories: out.histories,
        counters,
        momentum,
        momentum_window,
        stats_start_index: stats_start,
        wall_time_s: wall.elapsed().as_secs_f64(),
    })
}

fn table_min_h0(table: &CurveTable) -> f64 {
    let mut hint = 0;
    let mut m = f64::INFINITY;
    for i in 0..table.n_orientations() {
        let c = table.interpolated([(i, 1.0), (i, 0.0), (i, 0.0)]);
        m = m.min(c.h0_m());
    }
    let _ = &mut hint;
    m
}

fn accept(model: &mut Model, step: f64) {
    model.c.steps_accepted += 1;
    model.c.min_step_s = model.c.min_step_s.min(step);
    model.c.max_step_s = model.c.max_step_s.max(step);
}

fn process_positional(model: &mut Model, t: f64, y: &mut [f64]) {
    // Process every particle whose event is due (several may coincide).
    for _ in 0..4 {
        let mut any = false;
        for k in 0..model.n() {
            if model.slots[k].st.next_event_t_s <= t + 1e-13 * (1.0 + t) {
                model.positional_event(k, t, y);
                any = true;
            }
        }
        if !any {
            break;
        }
    }
    model.rebuild_lists();
}

/// The two ends of an accepted step: the data of its cubic Hermite
/// interpolant (dense output and event location).
struct StepEnds<'s> {
    /// Step start, s.
    t0_s: f64,
    /// Step size, s.
    tau_s: f64,
    y0: &'s [f64],
    y1: &'s [f64],
    f0: &'s [f64],
    f1: &'s [f64],
}

impl StepEnds<'_> {
    /// Component i of the interpolant at the step fraction s ∈ [0, 1].
    fn interp(&self, s: f64, i: usize) -> f64 {
        hermite(
            s, self.tau_s, self.y0[i], self.f0[i], self.y1[i], self.f1[i],
        )
    }
}

/// The interior extremum of a clearance over a step, on its cubic model:
/// the Hermite cubic of z2 (values `z0`, `z1`, slopes `v0`, `v1`, step
/// `tau_s`) plus the rest of the clearance `c − z2` (chamfer rise and, for
/// a rolling particle, −h*(0) of its turning orientation) varying linearly
/// from `c0 − z0` to `c1 − z1`. Returns the step fraction s ∈ (0, 1) and
/// the model value of the interior maximum of `sign·c` (sign = −1: the
/// minimum of c), or None when `sign·c` has no interior maximum.
#[allow(clippy::too_many_arguments)]
fn clearance_extremum(
    sign: f64,
    tau_s: f64,
    z0: f64,
    v0: f64,
    z1: f64,
    v1: f64,
    c0: f64,
    c1: f64,
) -> Option<(f64, f64)> {
    // c(s) = a3·s³ + a2·s² + a1·s + c0 (Hermite basis expanded; dz first
    // to avoid cancellation of the ~mm heights).
    let dz = z1 - z0;
    let a3 = -2.0 * dz + tau_s * (v0 + v1);
    let a2 = 3.0 * dz - tau_s * (2.0 * v0 + v1);
    let a1 = tau_s * v0 + (c1 - z1) - (c0 - z0);
    let eval = |s: f64| ((a3 * s + a2) * s + a1) * s + c0;
    // Roots of c'(s) = 3a3·s² + 2a2·s + a1, in the cancellation-free form.
    let disc = a2 * a2 - 3.0 * a3 * a1;
    if !(disc >= 0.0) {
        return None;
    }
    let q = -(a2 + a2.signum() * disc.sqrt());
    if q == 0.0 {
        return None;
    }
    let roots = [q / (3.0 * a3), a1 / q];
    roots
        .into_iter()
        .filter(|s| *s > 0.0 && *s < 1.0 && sign * (6.0 * a3 * s + 2.0 * a2) < 0.0)
        .map(|s| (s, eval(s)))
        .max_by(|a, b| (sign * a.1).total_cmp(&(sign * b.1)))
}

impl Model<'_> {
    /// One ROS2 trial step of size `tau_s` from `(t, y)`: writes `y1` and
    /// the error estimate `err`, returns the scaled error norm (≤ 1: accept).
    #[allow(clippy::too_many_arguments)]
    fn trial_step(
        &mut self,
        t: f64,
        tau_s: f64,
        y: &[f64],
        f0: &[f64],
        jac: &StructuredJacobian,
        work: &mut Ros2Work,
        y1: &mut [f64],
        err: &mut [f64],
    ) -> f64 {
        ros2_step(t, tau_s, y, f0, jac, work, y1, err, |tt, yy, dd| {
            self.rhs(tt, yy, dd, None)
        });
        error_norm(self, y, y1, err, self.cfg.rtol)
    }

    /// The first time, as a fraction s ∈ [0, 1] of the step `ends`, at
    /// which particle k's contact or hold event fires (see
    /// [`Self::event_state`]), or None; `c0`, `c1` are its clearances at the
    /// step ends.
    ///
    /// Two cases fire: the clearance is past its threshold at the step end,
    /// or it crosses the threshold and comes back inside the step (a
    /// grazing contact or a lift-off shorter than the step). The second is
    /// invisible at the step ends, and missing it is an error of first
    /// order in the step size (the particle keeps the wrong motion type for
    /// the excursion); counted in [`Counters::interior_events`] (test 1:
    /// about one run in 24 has one at rtol 1e-5). It is found at the
    /// interior extremum of the clearance's
    /// cubic model ([`clearance_extremum`]) and confirmed with the exact
    /// event function there. The first crossing is then bisected on the
    /// step's Hermite interpolant.
    fn first_event_in_step(&mut self, k: usize, ends: &StepEnds, c0: f64, c1: f64) -> Option<f64> {
        let motion = self.slots[k].st.motion;
        if motion != Motion::Held && !self.cfg.effects.rolling {
            return None;
        }
        let hyst = self.slots[k].st.hysteresis_m;
        // The same thresholds as `event_state`.
        let fires = |c: f64| match motion {
            Motion::Held => c >= 0.0,
            Motion::Carried => c < -hyst,
            Motion::Rolling => c > hyst,
        };
        // Signed distance to the threshold, < 0 (≤ 0 when held) once fired.
        let margin = |c: f64| match motion {
            Motion::Held => -c,
            Motion::Carried => c + hyst,
            Motion::Rolling => hyst - c,
        };
        let sign = if motion == Motion::Carried { -1.0 } else { 1.0 };
        let (t, tau) = (ends.t0_s, ends.tau_s);
        // (s, margin) of a fired point.
        let mut hi = if fires(c1) {
            Some((1.0, margin(c1)))
        } else {
            None
        };
        let (z0, z1) = (ends.y0[0], ends.y1[0]);
        if let Some((s, c_model)) =
            clearance_extremum(sign, tau, z0, ends.f0[0], z1, ends.f1[0], c0, c1)
        {
            if fires(c_model) {
                let (c, fired) =
                    self.event_state(k, t + s * tau, ends.interp(s, 0), ends.interp(s, 3 + k));
                if fired {
                    if hi.is_none() {
                        self.c.interior_events += 1;
                    }
                    hi = Some((s, margin(c)));
                }
            }
        }
        let (mut hi, mut g_hi) = hi?;
        let (c_start, fired0) = self.event_state(k, t, z0, ends.y0[3 + k]);
        if fired0 {
            return Some(0.0);
        }
        // Illinois (regula falsi) on the margin, keeping the bracket
        // "lo not fired, hi fired"; ends when the bracket is below 1e-13 s
        // or the fired point is within EVENT_TOL_M of the threshold.
        let (mut lo, mut g_lo) = (0.0_f64, margin(c_start));
        let mut side = 0;
        for _ in 0..100 {
            if (hi - lo) * tau < 1e-13 || g_hi > -EVENT_TOL_M {
                break;
            }
            let mut mid = if g_lo > g_hi {
                lo + (hi - lo) * g_lo / (g_lo - g_hi)
            } else {
                0.5 * (lo + hi)
            };
            if !(mid > lo && mid < hi) {
                mid = 0.5 * (lo + hi);
            }
            let (c, fired) = self.event_state(
                k,
                t + mid * tau,
                ends.interp(mid, 0),
                ends.interp(mid, 3 + k),
            );
            if fired {
                hi = mid;
                g_hi = margin(c);
                if side == -1 {
                    g_lo *= 0.5;
                }
                side = -1;
            } else {
                lo = mid;
                g_lo = margin(c);
                if side == 1 {
                    g_hi *= 0.5;
                }
                side = 1;
            }
        }
        Some(hi)
    }

    /// Processes particle k's contact or hold event at time t and brings
    /// `f`, `lin` (the right-hand side and linearisation at (t, y) before
    /// the event) up to date for the state after it.
    ///
    /// A contact flip changes neither the active list nor particle k's
    /// force: the anchor rotation is the rotation at t, so the orientation,
    /// curve, gap and ż2 are the same under either motion type (equal up
    /// to rounding), and only k's rolling rate dΦ_k/dt, its ∂/∂z2 and its
    /// event clearance change; those three entries are patched from the
    /// flip's own force evaluation instead of re-evaluating every particle.
    /// An inlet-hold release changes the lists and the force law (edge gap
    /// → local gap), so it re-evaluates the whole right-hand side.
    fn event_and_update(
        &mut self,
        k: usize,
        t: f64,
        y: &mut [f64],
        f: &mut [f64],
        lin: &mut Linearisation,
    ) {
        if self.slots[k].st.motion == Motion::Held {
            self.release_held(k, t, y);
            self.rebuild_lists();
            self.rhs(t, y, f, Some(lin));
        } else {
            let p = self.flip_contact(k, t, y);
            f[3 + k] = p.phi_dot;
            lin.jac.dphi_dz[k] = p.dphi_dz;
            lin.clearance_m[k] = p.clearance_m;
            #[cfg(debug_assertions)]
            self.check_patch(t, y, f, lin);
        }
    }

    /// Debug builds: the patched `f`, `lin` agree with a full evaluation
    /// at (t, y) (to rounding; the counters are left untouched).
    #[cfg(debug_assertions)]
    fn check_patch(&mut self, t: f64, y: &[f64], f: &[f64], lin: &Linearisation) {
        let counters = self.c.clone();
        let mut f_full = vec![0.0; f.len()];
        let mut lin_full = Linearisation::new(self.n());
        self.rhs(t, y, &mut f_full, Some(&mut lin_full));
        self.c = counters;
        // |a − b| ≤ 1e-9·(|a| + |b|) + abs.
        let close = |a: f64, b: f64, abs: f64| (a - b).abs() <= 1e-9 * (a.abs() + b.abs()) + abs;
        for (i, (a, b)) in f.iter().zip(&f_full).enumerate() {
            assert!(close(*a, *b, 1e-12), "patched rhs[{i}] = {a:e}, full {b:e}");
        }
        let (j, jf) = (&lin.jac, &lin_full.jac);
        assert!(close(j.dacc_dz_per_s2, jf.dacc_dz_per_s2, 1e-6));
        assert!(close(j.dacc_dv_per_s, jf.dacc_dv_per_s, 1e-9));
        for &k in self.active.iter().chain(&self.held) {
            assert!(close(j.dphi_dz[k], jf.dphi_dz[k], 1e-6));
            // Clearances (m) are differences of ~1 mm lengths.
            assert!(close(lin.clearance_m[k], lin_full.clearance_m[k], 1e-15));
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
    for &k in &model.active {
        if model.slots[k].st.motion == Motion::Rolling {
            let s = sc_p * (1.0 + y0[3 + k].abs().max(y1[3 + k].abs()));
            e = e.max(err[3 + k].abs() / s);
        }
    }
    if !e.is_finite() || y1.iter().any(|x| !x.is_finite()) {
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

/// Output sampling at the uniformly spaced times.
struct Outputs {
    dt: f64,
    n_out: usize,
    next: usize,
    stride: usize,
    record_histories: bool,
    ts: TimeSeries,
    histories: Vec<ParticleSample>,
    stats_start: usize,
    extrapolated_samples: u64,
    max_particle_force_n: f64,
    yi: Vec<f64>,
}

impl Outputs {
    fn new(cfg: &SimConfig, n_out: usize) -> Self {
        let t_settle = cfg.settle_travel_m / cfg.v_t_m_per_s;
        let stats_start =
            ((t_settle / cfg.output_dt_s).ceil() as usize).min(n_out.saturating_sub(1));
        Outputs {
            dt: cfg.output_dt_s,
            n_out,
            next: 0,
            stride: cfg.history_stride,
            record_histories: cfg.effects.particle_histories,
            ts: TimeSeries::default(),
            histories: Vec::new(),
            stats_start,
            extrapolated_samples: 0,
            max_particle_force_n: 0.0,
            yi: vec![0.0; 3 + cfg.n_particles],
        }
    }

    /// Samples every output time in (t0, t1] (and t = 0 on the first call)
    /// on the step's Hermite interpolant.
    #[allow(clippy::too_many_arguments)]
    fn sample(
        &mut self,
        model: &mut Model,
        t0: f64,
        y0: &[f64],
        y1: &[f64],
        f0: &[f64],
        f1: &[f64],
        step: f64,
        t1: f64,
    ) {
        while self.next < self.n_out {
            let to = self.next as f64 * self.dt;
            if to > t1 + 1e-12 * (1.0 + t1) {
                break;
            }
            let s = if step > 0.0 {
                ((to - t0) / step).clamp(0.0, 1.0)
            } else {
                0.0
            };
            for i in 0..self.yi.len() {
                self.yi[i] = hermite(s, step, y0[i], f0[i], y1[i], f1[i]);
            }
            let (z2, v) = (self.yi[0], self.yi[1]);
            let mut f_n = 0.0;
            let mut n_loaded = 0u32;
            let record = self.record_histories && self.next.is_multiple_of(self.stride);
            for k in 0..model.n() {
                let phi = self.yi[3 + k];
                let active =
                    model.slots[k].st.in_footprint || model.slots[k].st.motion == Motion::Held;
                let (p, dz2, extra) = if active {
                    let p = model.particle_force(k, to, z2, v, phi);
                    let (dz2, ex2) = if p.f_load_n > 0.0 {
                        let st = &mut model.slots[k].st;
                        let curve = if st.motion == Motion::Rolling {
                            model.table.curve_at(&st.r_body(phi), &mut st.facet_hint)
                        } else {
                            model.table.interpolated(model.slots[k].w)
                        };
                        let d = curve.dz2_m(p.f_load_n);
                        (d.dz2_m, d.extrapolated)
                    } else {
                        (0.0, false)
                    };
                    (p, dz2, p.extrapolated || ex2)
                } else {
                    (PForce::default(), 0.0, false)
                };
                f_n += p.f_n;
                if p.f_load_n > 0.0 {
                    n_loaded += 1;
                }
                if extra {
                    self.extrapolated_samples += 1;
                }
                self.max_particle_force_n = self.max_particle_force_n.max(p.f_load_n);
                if record {
                    let st = &model.slots[k].st;
                    let theta = st.theta_rad(to);
                    let [x, yk] = model.tri.position_m(st.rho_m, theta);
                    let r = st.r_body(phi);
                    self.histories.push(ParticleSample {
                        t_s: to,
                        particle: k,
                        x_m: x,
                        y_m: yk,
                        r_body: [r.x, r.y, r.z],
                        rot_body_to_world: st.rotation(to, phi),
                        lambda: st.motion.lambda(),
                        f_n: p.f_n,
                        f_load_n: p.f_load_n,
                        dz2_m: dz2,
                    });
                }
            }
            self.ts.t_s.push(to);
            self.ts.h0_m.push(z2);
            self.ts.h0dot_m_per_s.push(v);
            self.ts.fn_n.push(f_n);
            self.ts.n_loaded.push(n_loaded);
            self.ts.impulse_n_s.push(self.yi[2]);
            self.next += 1;
        }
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
}
