//! The particle model of a run: per-particle slots, force evaluation, the
//! right-hand side and the positional (footprint) events.

use super::ParticleKind;
use super::{equation_of_motion_eq3, load_weight_eq2, switch_threshold_m, Counters};
use crate::curves::eval::Interpolant;
use crate::dynamics::config::{InletHoldLoad, SimConfig};
use crate::dynamics::integrator::{hermite, StructuredJacobian};
use crate::dynamics::particles::{draw_rotation, sample_radius_eq4, Motion, ParticleState, Sector};
use crate::dynamics::tribometer::{EntryEdge, Tribometer};
use nalgebra::Matrix3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum PosEvent {
    Enter,
    Exit,
    Reentry,
    None,
}

pub(super) struct Slot {
    pub(super) st: ParticleState,
    /// Kind index (fixed for the run).
    pub(super) kind: usize,
    /// Grain length scale s (redrawn with the orientation at re-entry).
    pub(super) scale: f64,
    /// Interpolant (weights, base height) while not rolling (r constant).
    pub(super) ip: Interpolant,
    /// h*(0) while not rolling, m.
    pub(super) h0_m: f64,
    pub(super) next_kind: PosEvent,
    /// Index of the next footprint interval to enter.
    pub(super) next_interval: usize,
    /// The interval the particle is in (or held at).
    pub(super) current: Option<usize>,
    /// Under the footprint, carried and too short to touch over the current
    /// step (see [`Model::sleep_pass`]): not evaluated.
    pub(super) asleep: bool,
    /// The members of a statistical sample particle (docs/model.md §5.5),
    /// empty for a single particle. With members the slot is one body
    /// (position, motion type, rolling angle) and its `kind`, `scale`,
    /// `ip` and `st.rot_anchor` are unused; `h0_m` is the tallest
    /// member's zero-force height.
    pub(super) members: Vec<Member>,
    /// A contact flip inside the current step (see [`PendingFlip`]).
    pub(super) pending: Option<Box<PendingFlip>>,
    /// A footprint entry or exit inside the current step at which the
    /// particle is evaluated (see [`Transit`]).
    pub(super) transit: Option<Transit>,
}

/// A footprint entry or exit of a carried particle inside the step being
/// taken (`EventSteps::InStep`) that the gap may reach but that carries no
/// force at the event: its zero-force height h*(0) lies below every z2 of
/// the step plus the chamfer rise at the entry or exit point. The force is
/// then continuous across the event (zero on the far side and at the
/// event), and the particle is evaluated over the step: on the footprint
/// side as usual (an entering particle may become loaded further in, a
/// continuous onset located like any other), on the far side with no force
/// and the clearance `z2 + rise − h*(0)` (> 0, no event) of the event point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Transit {
    /// Event time, s.
    pub(super) t_e: f64,
    /// An entry (off the footprint before `t_e`), else an exit (off after).
    pub(super) enters: bool,
    /// The chamfer rise at the entry or exit point, m.
    pub(super) rise_m: f64,
}

impl Transit {
    /// Whether time t lies on the far side (off the footprint).
    #[inline]
    pub(super) fn off_at(&self, t: f64) -> bool {
        if self.enters {
            t < self.t_e
        } else {
            t > self.t_e
        }
    }
}

/// A contact flip of one slot (a particle or a sample particle) at time
/// `t_e` inside the step being taken (`EventSteps::InStep`): the slot's
/// kinematics are those of the slot before `t_e` and those of `post`
/// (anchored at `t_e`) after it, so its force, continuous at the flip, has
/// the kink of the flip inside the step where the error estimate sees it.
/// The slot's rolling angle is not integrated by the step but taken from
/// `phi` (below), and the flip is applied to the slot once the step is
/// accepted.
pub(super) struct PendingFlip {
    /// Flip time, s.
    pub(super) t_e: f64,
    /// The state after the flip (motion, anchor at `t_e`, hysteresis).
    pub(super) post: ParticleState,
    /// Every grain after the flip (see [`Slot::grain`]): anchored at `t_e`,
    /// with the interpolant and h*(0) of its orientation there when the
    /// slot is carried after the flip (unchanged when it rolls after it).
    pub(super) post_grains: Vec<Grain>,
    /// The slot's h*(0) after the flip (the tallest grain's when carried), m.
    pub(super) post_h0_m: f64,
    pub(super) phi: PendingPhi,
    /// The flip back that ends the spell begun by this flip inside the
    /// same step, if any.
    pub(super) back: Option<FlipBack>,
}

/// The flip back at `t_b` that ends, inside the same step, the spell a
/// pending flip begins: a release after a pending onset (the slot is then
/// carried in `post`, anchored at `t_b`, its orientation rolled by Φ(t_b)
/// of the onset, with the grains' interpolants and h*(0) there) or an
/// onset after a pending release (the slot rolls again from `t_b`).
pub(super) struct FlipBack {
    /// Time of the flip back, s.
    pub(super) t_b: f64,
    /// The state after the flip back (anchored at `t_b`).
    pub(super) post: ParticleState,
    /// Every grain after the flip back (see [`PendingFlip::post_grains`]).
    pub(super) post_grains: Vec<Grain>,
    /// The slot's h*(0) after the flip back (the tallest grain's when
    /// carried), m.
    pub(super) post_h0_m: f64,
    /// When the slot rolls after the flip back: its rolling rate at `t_b`
    /// (Φ from `t_b` by the trapezoidal rule, as [`PendingPhi::RollingAfter`]), 1/s.
    pub(super) rate_tb_per_s: Option<f64>,
}

impl FlipBack {
    /// Φ after the flip back at time t ≥ t_b, given the rolling rate
    /// `rate_t` at t (0 when carried), rad.
    #[inline]
    pub(super) fn phi(&self, t: f64, rate_t: f64) -> f64 {
        self.rate_tb_per_s
            .map_or(0.0, |r| 0.5 * (t - self.t_b) * (r + rate_t))
    }
}

/// Which of a pending flip's states holds at a time inside the step.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Phase {
    /// No pending flip, or before it: the slot's own state.
    Before,
    /// After the flip (and before its flip back, if any).
    After,
    /// After the flip back that ends the spell.
    Back,
}

impl PendingFlip {
    /// The phase at time t.
    #[inline]
    pub(super) fn phase(&self, t: f64) -> Phase {
        if t < self.t_e {
            Phase::Before
        } else if self.back.as_ref().is_some_and(|b| t >= b.t_b) {
            Phase::Back
        } else {
            Phase::After
        }
    }
}

/// One grain of a slot as the force law reads it: a single particle's own
/// data (its slot's kind, scale, interpolant and h*(0), its state's anchor
/// rotation and search hints) or one member's of a sample particle.
#[derive(Clone, Copy)]
pub(super) struct Grain {
    pub(super) kind: usize,
    /// Grain length scale s.
    pub(super) scale: f64,
    /// Rotation body → world at the slot's anchor time.
    pub(super) rot_anchor: Matrix3<f64>,
    /// Interpolant while the slot does not roll.
    pub(super) ip: Interpolant,
    /// h*(0) while the slot does not roll, m.
    pub(super) h0_m: f64,
    pub(super) facet_hint: usize,
    pub(super) segment_hint: usize,
}

impl Slot {
    /// The number of grains: the members of a sample particle, else 1.
    pub(super) fn n_grains(&self) -> usize {
        self.members.len().max(1)
    }

    /// Grain i as the slot holds it (before a pending flip).
    pub(super) fn grain(&self, i: usize) -> Grain {
        match self.members.get(i) {
            Some(m) => m.grain,
            None => Grain {
                kind: self.kind,
                scale: self.scale,
                rot_anchor: self.st.rot_anchor,
                ip: self.ip,
                h0_m: self.h0_m,
                facet_hint: self.st.facet_hint,
                segment_hint: self.st.segment_hint,
            },
        }
    }

    /// Stores grain i's anchor, interpolant, h*(0) and hints in the slot.
    pub(super) fn set_grain(&mut self, i: usize, g: &Grain) {
        match self.members.get_mut(i) {
            Some(m) => m.grain = *g,
            None => {
                self.st.rot_anchor = g.rot_anchor;
                self.ip = g.ip;
                self.h0_m = g.h0_m;
                self.st.facet_hint = g.facet_hint;
                self.st.segment_hint = g.segment_hint;
            }
        }
    }

    /// Stores grain i's search hints: in the pending flip's grain of
    /// `phase` after the flip, else in the slot.
    fn set_hints(&mut self, i: usize, phase: Phase, facet_hint: usize, segment_hint: usize) {
        if phase != Phase::Before {
            if let Some(p) = self.pending.as_deref_mut() {
                let g = match (phase, p.back.as_mut()) {
                    (Phase::Back, Some(b)) => &mut b.post_grains[i],
                    _ => &mut p.post_grains[i],
                };
                g.facet_hint = facet_hint;
                g.segment_hint = segment_hint;
                return;
            }
        }
        if let Some(m) = self.members.get_mut(i) {
            m.grain.facet_hint = facet_hint;
            m.grain.segment_hint = segment_hint;
        } else {
            self.st.facet_hint = facet_hint;
            self.st.segment_hint = segment_hint;
        }
    }

    /// The particle index and radius about the disc axis of grain i (slot `k`), m.
    pub(super) fn grain_particle(&self, k: usize, i: usize) -> (usize, f64) {
        match self.members.get(i) {
            Some(m) => (m.particle, m.rho_m),
            None => (k, self.st.rho_m),
        }
    }
}

/// The rolling angle of a particle with a pending flip.
pub(super) enum PendingPhi {
    /// Rolling before the flip: Φ(t) on the cubic Hermite interpolant of the
    /// step that located it (Φ is smooth there: the particle rolled over the
    /// whole of that step), frozen at Φ(t_e) (folded into `post`'s anchor)
    /// after it.
    RollingBefore {
        t0_s: f64,
        tau_s: f64,
        /// Φ and dΦ/dt at the ends of the locating step.
        ends: [f64; 4],
    },
    /// Rolling after the flip: Φ(t) = ∫_{t_e}^{t} |v1|/h by the trapezoidal
    /// rule between `t_e` (rate `rate_te`) and t (error ∝ (t − t_e)³·d²(1/h)/dt²).
    RollingAfter { rate_te_per_s: f64 },
}

impl PendingFlip {
    /// Φ before the flip at time t ≤ t_e, rad.
    pub(super) fn phi_before(&self, t: f64) -> f64 {
        match self.phi {
            PendingPhi::RollingBefore {
                t0_s,
                tau_s,
                ends: [y0, f0, y1, f1],
            } => {
                let s = ((t - t0_s) / tau_s).clamp(0.0, 1.0);
                hermite(s, tau_s, y0, f0, y1, f1)
            }
            PendingPhi::RollingAfter { .. } => 0.0,
        }
    }

    /// The rolling rate at t_e when the particle rolls after the flip, 1/s.
    pub(super) fn rate_after(&self) -> Option<f64> {
        match self.phi {
            PendingPhi::RollingAfter { rate_te_per_s } => Some(rate_te_per_s),
            PendingPhi::RollingBefore { .. } => None,
        }
    }
}

/// The gap at a particle in state `st` at time t, m: the inlet-edge gap
/// `z2 + full chamfer rise` when held, else z2 plus the chamfer rise at its
/// centre.
#[inline]
pub(super) fn local_gap_m(tri: &Tribometer, st: &ParticleState, t: f64, z2: f64) -> f64 {
    if st.motion == Motion::Held {
        z2 + tri.full_rise_m()
    } else {
        let s = st.theta_rad(t).sin();
        z2 + tri.chamfer_rise_m(tri.y_c_m + st.rho_m * s)
    }
}

/// One member of a sample particle: a particle of its own kind, size and
/// orientation that moves with its body (same angle about the disc axis,
/// same gap, contact state and rolling angle about the same axis, from its
/// own anchor rotation) and leaves its imprint on its own radius.
pub(super) struct Member {
    /// Global particle index (0 … n_p − 1; outputs and random stream).
    pub(super) particle: usize,
    /// The member's own radius about the disc axis, m (the one its particle
    /// draws in the exact run): where it is reported and stamped. The body
    /// moves on its first member's radius.
    pub(super) rho_m: f64,
    /// Kind, size, anchor rotation, interpolant and h*(0) (while the body
    /// does not roll) and search hints.
    pub(super) grain: Grain,
    /// The member's random stream (stream `particle`, as in the exact run).
    pub(super) rng: ChaCha8Rng,
}

/// One grain's share of its slot's force at one instant (see [`Grain`]).
#[derive(Clone, Copy, Default)]
pub(super) struct MemberForce {
    pub(super) f_n: f64,
    pub(super) f_load_n: f64,
    pub(super) dz2_m: f64,
    pub(super) extrapolated: bool,
}

/// Result of one particle's force evaluation.
#[derive(Clone, Copy, Default)]
pub(super) struct PForce {
    pub(super) f_n: f64,
    pub(super) f_load_n: f64,
    pub(super) df_dz: f64,
    pub(super) df_dv: f64,
    pub(super) phi_dot: f64,
    pub(super) dphi_dz: f64,
    pub(super) extrapolated: bool,
    /// h_local − h*(0), m.
    pub(super) clearance_m: f64,
    /// Grains looked into (their curve taken: rolling, or under the gap).
    pub(super) grains_evaluated: u32,
}

/// What an end-of-step evaluation records besides f: the Jacobian of the
/// next step and each active or held particle's event clearance
/// `h_local − h*(0)` (m), the endpoint values of the event functions.
#[derive(Debug, Clone)]
pub(super) struct Linearisation {
    pub(super) jac: StructuredJacobian,
    pub(super) clearance_m: Vec<f64>,
}

impl Linearisation {
    pub(super) fn new(n: usize) -> Self {
        Linearisation {
            jac: StructuredJacobian {
                dphi_dz: vec![0.0; n],
                ..Default::default()
            },
            clearance_m: vec![0.0; n],
        }
    }
}

pub(super) struct Model<'a> {
    pub(super) cfg: &'a SimConfig,
    pub(super) tri: Tribometer,
    pub(super) kinds: &'a [ParticleKind<'a>],
    /// Every size drawn per kind, m (summaries).
    pub(super) drawn_sizes_m: Vec<Vec<f64>>,
    pub(super) sector: Sector,
    pub(super) m2: f64,
    pub(super) g: f64,
    pub(super) omega_l: f64,
    pub(super) slots: Vec<Slot>,
    /// Particles under the footprint and free to move, increasing k.
    pub(super) active: Vec<usize>,
    /// Particles held at the inlet edge, increasing k.
    pub(super) held: Vec<usize>,
    /// The active particles that are evaluated (not asleep), increasing k.
    pub(super) awake: Vec<usize>,
    /// Asleep active particles by zero-force height (h*(0) bits, k), the
    /// tallest first; an entry is current while the slot is asleep with
    /// that height.
    pub(super) sleepers: BinaryHeap<(u64, usize)>,
    /// The evaluated particles: `awake` ∪ `held` in increasing k, then
    /// `transit_in`.
    pub(super) listed: Vec<usize>,
    /// The state components a step works on: 0, 1, 2 and 3 + k for k in `listed`.
    pub(super) state_idx: Vec<usize>,
    /// Scheduled positional events (time bits, particle), earliest first;
    /// an entry is current while it matches the slot's `next_event_t_s`
    /// (rescheduling pushes a new entry and leaves the old one to be skipped).
    pub(super) queue: BinaryHeap<Reverse<(u64, usize)>>,
    /// Re-entries that do not end a step (`EventSteps::InStep` and a sector
    /// whose ends lie far from the footprint, [`reentries_far_from_footprint`]),
    /// earliest first, current like `queue`; processed after the step that
    /// contains them, at their own time.
    pub(super) free_queue: BinaryHeap<Reverse<(u64, usize)>>,
    /// Whether re-entries go to `free_queue`.
    pub(super) free_reentries: bool,
    /// Whether footprint entries and exits of particles that carry no
    /// force across them may fall inside a step (`EventSteps::InStep`).
    pub(super) free_positional: bool,
    /// The entries and exits taken out of `queue` for the step being taken
    /// ([`Self::gather_in_step_positional`]), earliest first.
    pub(super) in_step_positional: std::collections::VecDeque<(f64, usize)>,
    /// The particles entering the footprint inside the step with a
    /// [`Transit`] (evaluated over the step, after `awake` and `held`).
    pub(super) transit_in: Vec<usize>,
    /// Entries and exits at or after this time end the step (set when one
    /// inside a trial step turned out to be reached by the gap), s.
    pub(super) in_step_block_t_s: f64,
    /// The smallest z2 the last trial step visits (stage value and Hermite
    /// interpolant, less a rounding margin), m; set when `free_positional`.
    pub(super) last_z_low_m: f64,
    /// The particles with a pending flip in the step being taken.
    pub(super) pending: Vec<usize>,
    /// The terms of the last trial step's stages after the first, one per
    /// stage evaluation of the method (`EventSteps::InStep`).
    pub(super) stage: Vec<StageTerms>,
    pub(super) c: Counters,
}

/// The per-particle terms of one stage's right-hand side in the last trial
/// step, kept with `EventSteps::InStep`. A retake of the step with flips
/// inside it (`retake_in_step`) starts from the same state, f and
/// Jacobian, so its second stage lies at the same point (t, z2, ż2): there
/// only the particles with a pending flip change their force, and the
/// other particles' terms are taken from here instead of evaluating them
/// again. A later stage (ROS34PW2) is reused when its point is the same,
/// which the key checks. The sums are formed in the same order from the
/// same terms, so the stage is the one a full evaluation gives, number for
/// number.
#[derive(Debug, Default)]
pub(super) struct StageTerms {
    /// Whether the terms are kept (`EventSteps::InStep`).
    keep: bool,
    /// The bits of (t, z2, ż2) of the kept stage.
    key: Option<[u64; 3]>,
    /// Per evaluated particle, in evaluation order: the particle, the bits
    /// of its rolling-angle argument and its terms (None: it had a pending
    /// flip, whose force is not reused).
    terms: Vec<(usize, u64, Option<StageTerm>)>,
    /// An empty buffer for the next terms.
    spare: Vec<(usize, u64, Option<StageTerm>)>,
}

#[cfg(test)]
thread_local! {
    /// Tests: evaluate every second stage in full (no terms kept), to
    /// compare with the reuse of [`StageTerms`].
    pub(super) static FULL_STAGES: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

impl StageTerms {
    /// No terms yet; `keep`: whether they are kept (tests may switch it off,
    /// `FULL_STAGES`).
    pub(super) fn new(keep: bool) -> Self {
        #[cfg(test)]
        let keep = keep && !FULL_STAGES.with(|f| f.get());
        StageTerms {
            keep,
            ..Default::default()
        }
    }
}

/// One particle's terms of the right-hand side (see [`StageTerms`]).
#[derive(Debug, Clone, Copy)]
struct StageTerm {
    /// Weighted normal force q·F_load, N.
    f_n: f64,
    /// q·dF/dh, N/m.
    df_dz: f64,
    /// F·dq/dż2, N·s/m.
    df_dv: f64,
    /// dΦ/dt, rad/s.
    phi_dot: f64,
}

impl<'a> Model<'a> {
    pub(super) fn n(&self) -> usize {
        self.slots.len()
    }

    /// Builds the particle lists from every slot (at the start).
    pub(super) fn rebuild_lists(&mut self) {
        self.active.clear();
        self.held.clear();
        for (k, s) in self.slots.iter().enumerate() {
            if s.st.motion == Motion::Held {
                self.held.push(k);
            } else if s.st.in_footprint {
                self.active.push(k);
            }
        }
        for s in self.slots.iter_mut() {
            s.asleep = false;
        }
        self.sleepers.clear();
        self.awake.clone_from(&self.active);
        self.rebuild_listed();
    }

    fn rebuild_listed(&mut self) {
        self.listed.clear();
        let (a, h) = (&self.awake, &self.held);
        let (mut i, mut j) = (0, 0);
        while i < a.len() || j < h.len() {
            if j == h.len() || (i < a.len() && a[i] < h[j]) {
                self.listed.push(a[i]);
                i += 1;
            } else {
                self.listed.push(h[j]);
                j += 1;
            }
        }
        self.listed.extend_from_slice(&self.transit_in);
        self.state_idx.clear();
        self.state_idx.extend([0, 1, 2]);
        self.state_idx.extend(self.listed.iter().map(|k| 3 + k));
    }

    /// Brings particle k's list membership up to date after a change of
    /// its motion type or footprint state: O(particles at the footprint).
    pub(super) fn refresh_membership(&mut self, k: usize) {
        let s = &self.slots[k].st;
        let (in_held, in_active) = (
            s.motion == Motion::Held,
            s.motion != Motion::Held && s.in_footprint,
        );
        let mut changed = sorted_set(&mut self.held, k, in_held);
        changed |= sorted_set(&mut self.active, k, in_active);
        // A particle that changed state is evaluated until the next sleep pass.
        self.slots[k].asleep = false;
        changed |= sorted_set(&mut self.awake, k, in_active);
        if changed {
            self.rebuild_listed();
        }
    }

    /// The tallest asleep particle's zero-force height, m (−∞: none).
    pub(super) fn tallest_sleeper_m(&mut self) -> f64 {
        while let Some(&(bits, k)) = self.sleepers.peek() {
            let s = &self.slots[k];
            if s.asleep && s.h0_m.to_bits() == bits {
                return s.h0_m;
            }
            self.sleepers.pop();
        }
        f64::NEG_INFINITY
    }

    /// Wakes every asleep particle with h*(0) ≥ `z2_m` at the step start
    /// (t, y): its f and Jacobian entries are 0 (it is carried) and its event
    /// clearance is evaluated. Returns whether any woke.
    pub(super) fn wake_down_to(
        &mut self,
        z2_m: f64,
        t: f64,
        y: &[f64],
        f: &mut [f64],
        lin: &mut Linearisation,
    ) -> bool {
        let mut woke = false;
        while self.tallest_sleeper_m() >= z2_m {
            let (_, k) = self.sleepers.pop().expect("a current sleeper");
            self.slots[k].asleep = false;
            sorted_set(&mut self.awake, k, true);
            let p = self.particle_force(k, t, y[0], y[1], y[3 + k]);
            f[3 + k] = p.phi_dot;
            lin.jac.dphi_dz[k] = p.dphi_dz;
            lin.clearance_m[k] = p.clearance_m;
            woke = true;
        }
        if woke {
            self.rebuild_listed();
        }
        woke
    }

    /// Before a step of size `tau_s` from (t, y): puts to sleep the awake
    /// carried particles under the footprint whose zero-force height lies
    /// well below the gap, and wakes the asleep ones that the gap may reach.
    ///
    /// The gap at a particle is z2 plus a chamfer rise ≥ 0, so a carried
    /// particle with h*(0) below every z2 the step evaluates carries no
    /// force and has no contact event in it: leaving it out changes no
    /// number of the run (the sums lose exact zeros). The margin is a guess
    /// from the step start (`2·|ż2|·τ + |z̈2|·τ²`); [`Model::trial_step`]
    /// checks the z2 the step actually visits and retakes it with more
    /// particles awake when a sleeper could have been reached.
    pub(super) fn sleep_pass(
        &mut self,
        t: f64,
        y: &[f64],
        f: &mut [f64],
        lin: &mut Linearisation,
        tau_s: f64,
    ) {
        let (z2, v, acc) = (y[0], y[1], f[1]);
        let margin = 2.0 * v.abs() * tau_s + acc.abs() * tau_s * tau_s + 1e-9 * z2.abs();
        let wake_at = z2 - margin;
        self.wake_down_to(wake_at, t, y, f, lin);
        // Sleep only clearly below the wake level (no churn).
        let sleep_below = wake_at - margin;
        let before = self.awake.len();
        let (slots, sleepers) = (&mut self.slots, &mut self.sleepers);
        self.awake.retain(|&k| {
            let s = &mut slots[k];
            if s.st.motion == Motion::Carried && s.h0_m < sleep_below {
                s.asleep = true;
                sleepers.push((s.h0_m.to_bits(), k));
                false
            } else {
                true
            }
        });
        if self.awake.len() != before {
            self.rebuild_listed();
        }
    }

    /// The time of the earliest scheduled positional event, s (∞: none).
    pub(super) fn next_positional_t(&mut self) -> f64 {
        while let Some(&Reverse((bits, k))) = self.queue.peek() {
            if self.slots[k].st.next_event_t_s.to_bits() == bits {
                return f64::from_bits(bits);
            }
            self.queue.pop();
        }
        f64::INFINITY
    }

    /// Removes and returns, in increasing k, every particle whose scheduled
    /// positional event is due at or before `t_s`.
    pub(super) fn pop_due(&mut self, t_s: f64, due: &mut Vec<usize>) {
        due.clear();
        while let Some(&Reverse((bits, k))) = self.queue.peek() {
            let te = f64::from_bits(bits);
            if self.slots[k].st.next_event_t_s.to_bits() != bits {
                self.queue.pop();
                continue;
            }
            if te > t_s {
                break;
            }
            self.queue.pop();
            due.push(k);
        }
        due.sort_unstable();
        due.dedup();
    }

    /// Slot k's state, rolling angle and grain i at time t inside the
    /// current step, given its Φ component `phi` and z2 (a pending flip
    /// chooses them by time, see [`PendingFlip`]).
    pub(super) fn grain_at(
        &self,
        k: usize,
        i: usize,
        t: f64,
        z2: f64,
        phi: f64,
    ) -> (&ParticleState, f64, Grain) {
        let slot = &self.slots[k];
        match slot.pending.as_deref() {
            None => (&slot.st, phi, slot.grain(i)),
            Some(p) if p.phase(t) == Phase::Back => {
                let b = p.back.as_ref().expect("phase Back");
                let h = local_gap_m(&self.tri, &b.post, t, z2);
                let phi = b.phi(t, self.omega_l * b.post.rho_m / h);
                (&b.post, phi, b.post_grains[i])
            }
            Some(p) if t >= p.t_e => {
                let phi = match p.rate_after() {
                    Some(rate) => {
                        let h = local_gap_m(&self.tri, &p.post, t, z2);
                        0.5 * (t - p.t_e) * (rate + self.omega_l * p.post.rho_m / h)
                    }
                    None => 0.0,
                };
                (&p.post, phi, p.post_grains[i])
            }
            Some(p) => (&slot.st, p.phi_before(t), slot.grain(i)),
        }
    }

    /// The earliest free re-entry (time, particle), current entries only.
    fn peek_free_reentry(&mut self) -> Option<(f64, usize)> {
        while let Some(&Reverse((bits, k))) = self.free_queue.peek() {
            let s = &self.slots[k];
            if s.st.next_event_t_s.to_bits() != bits || s.next_kind != PosEvent::Reentry {
                self.free_queue.pop();
                continue;
            }
            return Some((f64::from_bits(bits), k));
        }
        None
    }

    /// Removes and returns the earliest event due at or before `t_s` that
    /// does not end the step: a free re-entry or an entry or exit taken
    /// for the step (time, particle, whether it is one of the latter).
    pub(super) fn pop_free_due(&mut self, t_s: f64) -> Option<(f64, usize, bool)> {
        let re = self.peek_free_reentry().filter(|&(te, _)| te <= t_s);
        let pos = self
            .in_step_positional
            .front()
            .copied()
            .filter(|&(te, _)| te <= t_s);
        match (re, pos) {
            (Some((tr, k)), p) if p.is_none_or(|(tp, _)| tr < tp) => {
                self.free_queue.pop();
                Some((tr, k, false))
            }
            (_, Some((tp, k))) => {
                self.in_step_positional.pop_front();
                Some((tp, k, true))
            }
            _ => None,
        }
    }

    /// `EventSteps::InStep`: takes out of `queue` the footprint entries and
    /// exits before `horizon_s` (and before `in_step_block_t_s`) that may
    /// fall inside the next step, in time order, up to the first event that
    /// must end the step; first puts back those taken for the previous try.
    ///
    /// One may when the particle is carried with a zero-force height h*(0)
    /// below `z2_limit_m` (a guess of the lowest z2 of the step, checked on
    /// the trial step by [`Self::in_step_positional_reached`]) and its
    /// following positional event lies beyond `horizon_s`. The gap at a
    /// particle is z2 plus a chamfer rise ≥ 0, so such a particle carries no
    /// force and has no contact event on either side of the event: the
    /// right-hand side of the step does not see it (an entry does not
    /// interfere, an exit carries no force), as for an asleep particle.
    ///
    /// One may also, with a [`Transit`], when h*(0) lies below `z2_limit_m`
    /// plus the chamfer rise at the entry or exit point (h*(0) of the
    /// tallest member for a sample body): no force at the event, so the force is
    /// continuous across it, and the particle is evaluated over the step.
    /// An entering one is added to `transit_in`, and its entries of `f`,
    /// `lin` at the step start (state `y`) are set (rolling rate 0, the
    /// clearance of the entry point).
    pub(super) fn gather_in_step_positional(
        &mut self,
        z2_limit_m: f64,
        horizon_s: f64,
        y: &[f64],
        f: &mut [f64],
        lin: &mut Linearisation,
    ) {
        while let Some((te, k)) = self.in_step_positional.pop_front() {
            self.slots[k].transit = None;
            self.queue.push(Reverse((te.to_bits(), k)));
        }
        let had_transit_in = !self.transit_in.is_empty();
        self.transit_in.clear();
        let theta_max = self.sector.theta_max_rad;
        while let Some(&Reverse((bits, k))) = self.queue.peek() {
            let s = &self.slots[k];
            if s.st.next_event_t_s.to_bits() != bits {
                self.queue.pop();
                continue;
            }
            let te = f64::from_bits(bits);
            if te > horizon_s || te >= self.in_step_block_t_s {
                break;
            }
            let w = s.st.omega_pos_rad_per_s;
            // The angle from this event to the particle's next one.
            let dtheta = match (s.next_kind, s.current) {
                (PosEvent::Enter, _) => {
                    let iv = s.st.intervals[s.next_interval];
                    iv.theta_out_rad.min(theta_max) - iv.theta_in_rad
                }
                (PosEvent::Exit, Some(i)) => {
                    let out = s.st.intervals[i].theta_out_rad;
                    let next =
                        s.st.intervals
                            .get(i + 1)
                            .map_or(theta_max, |iv| iv.theta_in_rad.min(theta_max));
                    next - out
                }
                _ => break,
            };
            let movable = s.st.motion == Motion::Carried && w > 0.0 && te + dtheta / w > horizon_s;
            if !movable {
                break;
            }
            if !(s.h0_m < z2_limit_m) {
                // The entry or exit point (θ at te) and its chamfer rise.
                let enters = s.next_kind == PosEvent::Enter;
                let theta_e = s.st.theta_rad(te);
                let [_, y_e] = self.tri.position_m(s.st.rho_m, theta_e);
                let rise_m = self.tri.chamfer_rise_m(y_e);
                if !(s.h0_m < z2_limit_m + rise_m) {
                    break;
                }
                self.slots[k].transit = Some(Transit {
                    t_e: te,
                    enters,
                    rise_m,
                });
                if enters {
                    self.transit_in.push(k);
                    f[3 + k] = 0.0;
                    lin.jac.dphi_dz[k] = 0.0;
                    lin.clearance_m[k] = y[0] + rise_m - self.slots[k].h0_m;
                }
            }
            self.queue.pop();
            self.in_step_positional.push_back((te, k));
        }
        if had_transit_in || !self.transit_in.is_empty() {
            self.rebuild_listed();
        }
    }

    /// The earliest entry or exit taken for the step that falls at or before
    /// `t1_s` and whose particle the last trial step's gap may reach
    /// (h*(0) ≥ [`Self::last_z_low_m`], plus the chamfer rise at the event
    /// point for a [`Transit`]: a force at the event), or None.
    pub(super) fn in_step_positional_reached(&self, t1_s: f64) -> Option<f64> {
        self.in_step_positional
            .iter()
            .take_while(|&&(te, _)| te <= t1_s)
            .find(|&&(_, k)| {
                let s = &self.slots[k];
                let rise = s.transit.map_or(0.0, |tr| tr.rise_m);
                !(s.h0_m < self.last_z_low_m + rise)
            })
            .map(|&(te, _)| te)
    }

    /// Before particle k's entry or exit taken inside the accepted step is
    /// processed: ends its [`Transit`]; returns whether it had one.
    pub(super) fn end_transit(&mut self, k: usize) -> bool {
        let Some(tr) = self.slots[k].transit.take() else {
            return false;
        };
        if tr.enters {
            self.transit_in.retain(|&j| j != k);
            self.rebuild_listed();
        }
        true
    }

    /// After an entry taken inside the step: particle k is carried below
    /// every z2 of the step, so it enters asleep (not evaluated; the next
    /// sleep pass wakes it if the gap may reach it).
    pub(super) fn enter_asleep(&mut self, k: usize) {
        if sorted_set(&mut self.awake, k, false) {
            let s = &mut self.slots[k];
            s.asleep = true;
            self.sleepers.push((s.h0_m.to_bits(), k));
            self.rebuild_listed();
        }
    }

    /// Force of active or held slot k at time t (Eq. 2 weighting, §1.4
    /// inversion): the sum over its grains (one for a particle, the members
    /// of a sample particle, docs/model.md §5.5) of `q·F_load` at the slot's
    /// local gap, one weight q (one position and velocity), the clearance
    /// that of the tallest grain. A held slot sits at the inlet edge: its
    /// gap is `h_edge = z2 + full chamfer rise` (the same number as its
    /// release test in [`Self::event_state`]), so its force is continuous
    /// at release; it carries that force only under
    /// [`InletHoldLoad::EdgeGap`]. With a pending flip the state is chosen
    /// by t and Φ is the pending one (`phi` is ignored, the rolling rate
    /// entries are 0: the step does not integrate that slot's Φ).
    #[inline]
    pub(super) fn particle_force(&mut self, k: usize, t: f64, z2: f64, v: f64, phi: f64) -> PForce {
        self.grain_forces(k, t, z2, v, phi, None)
    }

    /// [`Self::particle_force`]; `each` (outputs) receives every grain's
    /// force and Δz2*(F_load). A slot that does not roll and whose tallest
    /// grain clears the gap is not looked into (without `each`), nor is a
    /// grain that does not roll and clears the gap (its h*(0) is kept from
    /// the last motion change).
    pub(super) fn grain_forces(
        &mut self,
        k: usize,
        t: f64,
        z2: f64,
        v: f64,
        phi: f64,
        mut each: Option<&mut Vec<MemberForce>>,
    ) -> PForce {
        let kinds = self.kinds;
        let (omega_l, cfg) = (self.omega_l, self.cfg);
        let tri = &self.tri;
        let slot = &mut self.slots[k];
        if let Some(e) = each.as_deref_mut() {
            e.clear();
        }
        if let Some(tr) = slot.transit.filter(|tr| tr.off_at(t)) {
            // Off the footprint in a transit inside the step: no force.
            if let Some(e) = each.as_deref_mut() {
                e.extend((0..slot.n_grains()).map(|_| MemberForce::default()));
            }
            return PForce {
                clearance_m: z2 + tr.rise_m - slot.h0_m,
                ..Default::default()
            };
        }
        let pending = slot.pending.is_some();
        // A pending flip selects the state by time and supplies Φ.
        let phase = slot
            .pending
            .as_deref()
            .map_or(Phase::Before, |p| p.phase(t));
        let after = phase == Phase::After;
        let (h, col, motion, speed1, h0_slot) = {
            let (st, h0_slot) = match slot.pending.as_deref() {
                Some(p) if phase == Phase::Back => {
                    let b = p.back.as_ref().expect("phase Back");
                    (&b.post, b.post_h0_m)
                }
                Some(p) if after => (&p.post, p.post_h0_m),
                _ => (&slot.st, slot.h0_m),
            };
            let h = local_gap_m(tri, st, t, z2);
            let speed1 = omega_l * st.rho_m;
            let phi = match slot.pending.as_deref() {
                None => phi,
                Some(p) if phase == Phase::Back => {
                    p.back.as_ref().expect("phase Back").phi(t, speed1 / h)
                }
                Some(p) if after => match p.rate_after() {
                    Some(rate) => 0.5 * (t - p.t_e) * (rate + speed1 / h),
                    None => 0.0,
                },
                Some(p) => p.phi_before(t),
            };
            // The rolled direction, shared by every grain (r = R_aᵀ·col).
            (h, st.roll_column(phi), st.motion, speed1, h0_slot)
        };
        let rolling = motion == Motion::Rolling;
        let mut out = PForce::default();
        if rolling && !pending {
            out.phi_dot = speed1 / h;
            out.dphi_dz = -speed1 / (h * h);
        }
        let carries =
            motion != Motion::Held || cfg.effects.inlet_hold_load == InletHoldLoad::EdgeGap;
        if !rolling && (h >= h0_slot || !carries) && each.is_none() {
            out.clearance_m = h - h0_slot;
            return out;
        }
        let (q, dq) = if cfg.effects.load_unload_weighting {
            load_weight_eq2(v, speed1)
        } else {
            (1.0, 0.0)
        };
        let mut h0_max = f64::NEG_INFINITY;
        for i in 0..slot.n_grains() {
            let g = match slot.pending.as_deref() {
                Some(p) if phase == Phase::Back => {
                    p.back.as_ref().expect("phase Back").post_grains[i]
                }
                Some(p) if after => p.post_grains[i],
                _ => slot.grain(i),
            };
            if !rolling && (h >= g.h0_m || !carries) {
                // Not rolling and clear of the gap: no force.
                h0_max = h0_max.max(g.h0_m);
                if let Some(e) = each.as_deref_mut() {
                    e.push(MemberForce::default());
                }
                continue;
            }
            out.grains_evaluated += 1;
            let table = kinds[g.kind].table.scaled(g.scale);
            let (mut facet_hint, mut segment_hint) = (g.facet_hint, g.segment_hint);
            let curve = if rolling {
                table.curve_at(&(g.rot_anchor.transpose() * col), &mut facet_hint)
            } else {
                table.table().curve(g.ip)
            };
            let h0 = curve.h0_m();
            h0_max = h0_max.max(h0);
            let mut mf = MemberForce::default();
            if carries && h < h0 {
                let fl = curve.force_load_n(h, &mut segment_hint);
                out.f_load_n += fl.force_n;
                out.f_n += q * fl.force_n;
                out.df_dz += q * fl.dforce_dgap_n_per_m;
                out.df_dv += fl.force_n * dq;
                out.extrapolated |= fl.extrapolated;
                if each.is_some() && fl.force_n > 0.0 {
                    let d = curve.dz2_m(fl.force_n);
                    mf = MemberForce {
                        f_n: q * fl.force_n,
                        f_load_n: fl.force_n,
                        dz2_m: d.dz2_m,
                        extrapolated: fl.extrapolated || d.extrapolated,
                    };
                } else {
                    mf.extrapolated = fl.extrapolated;
                }
            }
            slot.set_hints(i, phase, facet_hint, segment_hint);
            if let Some(e) = each.as_deref_mut() {
                e.push(mf);
            }
        }
        out.clearance_m = h - h0_max;
        out
    }

    /// Right-hand side of Eq. 3 (+ Q and rolling angles); fills the
    /// Jacobian and the event clearances of `lin` when given.
    /// Only the components of the listed particles are written: the
    /// others (f = 0, no Jacobian entry) are never read (see
    /// [`crate::dynamics::integrator`]).
    pub(super) fn rhs(
        &mut self,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
        lin: Option<&mut Linearisation>,
    ) {
        self.rhs_terms(t, y, dy, lin, None);
    }

    /// [`Self::rhs`] at stage evaluation `stage` (0: the second stage) of a
    /// trial step: with `EventSteps::InStep` the terms are kept per stage,
    /// and while flips are pending the kept terms of the particles without
    /// one are reused at the same (t, z2, ż2, Φ_k).
    pub(super) fn stage_rhs(&mut self, stage: usize, t: f64, y: &[f64], dy: &mut [f64]) {
        let keep = self.stage[stage].keep.then_some(stage);
        self.rhs_terms(t, y, dy, None, keep);
    }

    fn rhs_terms(
        &mut self,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
        mut lin: Option<&mut Linearisation>,
        keep: Option<usize>,
    ) {
        self.c.rhs_evaluations += 1;
        let (z2, v) = (y[0], y[1]);
        let (mut f_n, mut a, mut b) = (0.0, 0.0, 0.0);
        let n_active = self.awake.len();
        let n_held = self.held.len();
        let key = [t.to_bits(), z2.to_bits(), v.to_bits()];
        let rises_nonnegative = self.tri.full_rise_m() >= 0.0;
        let reuse =
            keep.is_some_and(|s| !self.pending.is_empty() && self.stage[s].key == Some(key));
        // The kept terms to read (empty unless reused); the buffers are
        // swapped, not reallocated.
        let mut old = match keep {
            Some(s) => std::mem::take(&mut self.stage[s].spare),
            None => Vec::new(),
        };
        if let Some(s) = keep {
            let st = &mut self.stage[s];
            if reuse {
                std::mem::swap(&mut old, &mut st.terms);
            }
            st.key = Some(key);
            st.terms.clear();
        }
        for i in 0..n_active + n_held + self.transit_in.len() {
            // Held particles carry load too (module docs, "inlet hold").
            let k = if i < n_active {
                self.awake[i]
            } else if i < n_active + n_held {
                self.held[i - n_active]
            } else {
                self.transit_in[i - n_active - n_held]
            };
            let phi_bits = y[3 + k].to_bits();
            let pending = self.slots[k].pending.is_some();
            let kept = match old.get(i) {
                Some(&(kk, pb, Some(term))) if kk == k && pb == phi_bits && !pending => Some(term),
                _ => None,
            };
            let p = match kept {
                Some(term) => PForce {
                    f_n: term.f_n,
                    df_dz: term.df_dz,
                    df_dv: term.df_dv,
                    phi_dot: term.phi_dot,
                    ..Default::default()
                },
                None => {
                    // Without `lin` (a stage) the clearance is not needed:
                    // a slot that does not roll, without a pending flip and
                    // with h*(0) at or below z2 clears the gap (z2 plus a
                    // chamfer rise ≥ 0) and carries no force; its position
                    // angle (a `sin`) is not needed.
                    let slot = &self.slots[k];
                    let clear = lin.is_none()
                        && slot.pending.is_none()
                        && slot.st.motion != Motion::Rolling
                        && z2 >= slot.h0_m
                        && rises_nonnegative;
                    let p = if clear {
                        PForce::default()
                    } else {
                        self.particle_force(k, t, z2, v, y[3 + k])
                    };
                    self.c.particle_force_evaluations += 1;
                    self.c.grain_force_evaluations += u64::from(p.grains_evaluated);
                    if p.f_load_n > 0.0 {
                        self.c.loaded_force_evaluations += 1;
                    }
                    if p.extrapolated {
                        self.c.extrapolated_evaluations += 1;
                    }
                    p
                }
            };
            if let Some(s) = keep {
                let term = (!pending).then_some(StageTerm {
                    f_n: p.f_n,
                    df_dz: p.df_dz,
                    df_dv: p.df_dv,
                    phi_dot: p.phi_dot,
                });
                self.stage[s].terms.push((k, phi_bits, term));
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
        if let Some(s) = keep {
            old.clear();
            self.stage[s].spare = old;
        }
        if let Some(Linearisation { jac: j, .. }) = lin {
            j.dacc_dz_per_s2 = a / self.m2;
            j.dacc_dv_per_s = b / self.m2;
            j.mass_kg = self.m2;
        }
    }

    /// Event function of particle k and whether it has fired:
    /// active carried: onset when clearance < −hysteresis; rolling: release
    /// when clearance > hysteresis; held: release when the inlet-edge gap ≥ h*(0).
    pub(super) fn event_state(&mut self, k: usize, t: f64, z2: f64, phi: f64) -> (f64, bool) {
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
    pub(super) fn schedule(&mut self, k: usize, t: f64) {
        let theta_max = self.sector.theta_max_rad;
        let s = &mut self.slots[k];
        let (te, kind) = next_positional(&s.st, s.current, s.next_interval, theta_max, t);
        s.next_kind = kind;
        s.st.next_event_t_s = te;
        if te.is_finite() {
            // Times are ≥ 0, so their bit patterns sort like the numbers.
            if kind == PosEvent::Reentry && self.free_reentries {
                self.free_queue.push(Reverse((te.to_bits(), k)));
            } else {
                self.queue.push(Reverse((te.to_bits(), k)));
            }
        }
    }

    /// Re-anchors particle k at time t (folds the rolling angle into the
    /// anchor rotation), so that its motion type or speed can change.
    pub(super) fn reanchor(&mut self, k: usize, t: f64, y: &mut [f64], theta_exact: Option<f64>) {
        let s = &mut self.slots[k];
        let phi = y[3 + k];
        let rot = s.st.rotation(t, phi);
        for m in s.members.iter_mut() {
            m.grain.rot_anchor = s.st.rotation_of(&m.grain.rot_anchor, t, phi);
        }
        let theta = theta_exact.unwrap_or_else(|| s.st.theta_rad(t));
        s.st.rot_anchor = rot;
        s.st.theta_anchor_rad = theta;
        s.st.t_anchor_s = t;
        y[3 + k] = 0.0;
    }

    pub(super) fn set_motion(&mut self, k: usize, motion: Motion) {
        let omega = match motion {
            Motion::Carried => self.omega_l,
            Motion::Rolling => 0.5 * self.omega_l,
            Motion::Held => 0.0,
        };
        let kinds = self.kinds;
        let s = &mut self.slots[k];
        s.st.motion = motion;
        s.st.omega_pos_rad_per_s = omega;
        s.st.hysteresis_m = switch_threshold_m(motion);
        if motion != Motion::Rolling {
            // Every grain's interpolant at its orientation now; the slot's
            // h*(0) is the tallest grain's.
            let mut h0_max = f64::NEG_INFINITY;
            for i in 0..s.n_grains() {
                let mut g = s.grain(i);
                let table = kinds[g.kind].table.scaled(g.scale);
                let r = s.st.r_body_of(&g.rot_anchor, 0.0);
                g.ip = table.interpolant(&r, &mut g.facet_hint);
                g.h0_m = table.table().curve(g.ip).h0_m();
                h0_max = h0_max.max(g.h0_m);
                s.set_grain(i, &g);
            }
            s.h0_m = h0_max;
        }
    }

    /// Flips the contact state of active particle k at time t; returns
    /// its force evaluation under the new motion type at (t, y).
    pub(super) fn flip_contact(&mut self, k: usize, t: f64, y: &mut [f64]) -> PForce {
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
    pub(super) fn release_held(&mut self, k: usize, t: f64, y: &mut [f64]) {
        self.reanchor(k, t, y, None);
        self.set_motion(k, Motion::Carried);
        self.slots[k].st.in_footprint = true;
        self.c.inlet_releases += 1;
        self.schedule(k, t);
        self.refresh_membership(k);
    }

    /// Processes particle k's scheduled positional event at time t.
    pub(super) fn positional_event(&mut self, k: usize, t: f64, y: &mut [f64]) {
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
                    if self.cfg.effects.inlet_hold_load == InletHoldLoad::EdgeGap {
                        // Held = squeezed at the edge = loaded (module docs).
                        self.c.first_contact_t_s.get_or_insert(t);
                    }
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
                if self.cfg.effects.reentry_redraw && !s.members.is_empty() {
                    // Each member draws from its own stream what its particle
                    // draws in the exact run; the first member's radius is the body's.
                    for m in s.members.iter_mut() {
                        let xi1: f64 = m.rng.random();
                        m.rho_m = sample_radius_eq4(&sector, xi1);
                        m.grain.rot_anchor = draw_rotation(&mut m.rng);
                        let kind = &self.kinds[m.grain.kind];
                        m.grain.scale = kind.draw_scale(&mut m.rng);
                        if !kind.size.is_single() {
                            self.drawn_sizes_m[m.grain.kind]
                                .push(m.grain.scale * kind.reference_size_m);
                        }
                    }
                    s.st.rho_m = s.members[0].rho_m;
                    s.st.intervals = self.tri.footprint_intervals(s.st.rho_m);
                } else if self.cfg.effects.reentry_redraw {
                    let xi1: f64 = s.st.rng.random();
                    s.st.rho_m = sample_radius_eq4(&sector, xi1);
                    s.st.rot_anchor = draw_rotation(&mut s.st.rng);
                    s.st.intervals = self.tri.footprint_intervals(s.st.rho_m);
                    let kind = &self.kinds[s.kind];
                    s.scale = kind.draw_scale(&mut s.st.rng);
                    if !kind.size.is_single() {
                        self.drawn_sizes_m[s.kind].push(s.scale * kind.reference_size_m);
                    }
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
        self.refresh_membership(k);
    }

    /// Sets in_footprint / current / next_interval from θ(t).
    pub(super) fn locate(&mut self, k: usize, t: f64) {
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

/// The next positional event after time t of a particle in state `st`
/// with the footprint bookkeeping `current`, `next_interval` (see
/// [`Slot`]): its time (∞: none) and kind.
pub(super) fn next_positional(
    st: &ParticleState,
    current: Option<usize>,
    next_interval: usize,
    theta_max: f64,
    t: f64,
) -> (f64, PosEvent) {
    let w = st.omega_pos_rad_per_s;
    if w <= 0.0 {
        return (f64::INFINITY, PosEvent::None);
    }
    let theta = st.theta_rad(t);
    let (mut target, mut kind) = (theta_max, PosEvent::Reentry);
    if let Some(i) = current {
        if st.intervals[i].theta_out_rad < target {
            target = st.intervals[i].theta_out_rad;
            kind = PosEvent::Exit;
        }
    } else if let Some(iv) = st.intervals.get(next_interval) {
        if iv.theta_in_rad < target {
            target = iv.theta_in_rad;
            kind = PosEvent::Enter;
        }
    }
    (t + ((target - theta) / w).max(0.0), kind)
}

/// Puts `k` into (`member`) or out of the increasing list `v`; true when
/// that changed `v`.
fn sorted_set(v: &mut Vec<usize>, k: usize, member: bool) -> bool {
    match (v.binary_search(&k), member) {
        (Err(i), true) => {
            v.insert(i, k);
            true
        }
        (Ok(i), false) => {
            v.remove(i);
            true
        }
        _ => false,
    }
}
