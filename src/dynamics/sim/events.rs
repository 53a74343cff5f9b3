//! Event location on an accepted step (contact onset/release, inlet-hold
//! release) and the trial step.

use super::model::{
    local_gap_m, next_positional, FlipBack, Grain, Linearisation, Model, PendingFlip, PendingPhi,
};
use super::{error_norm, switch_threshold_m, EVENT_TOL_M};
use crate::dynamics::integrator::{hermite, StepWork};
use crate::dynamics::particles::{Motion, ParticleState};

/// The two ends of an accepted step: the data of its cubic Hermite
/// interpolant (dense output and event location).
pub(super) struct StepEnds<'s> {
    /// Step start, s.
    pub(super) t0_s: f64,
    /// Step size, s.
    pub(super) tau_s: f64,
    pub(super) y0: &'s [f64],
    pub(super) y1: &'s [f64],
    pub(super) f0: &'s [f64],
    pub(super) f1: &'s [f64],
}

impl StepEnds<'_> {
    /// Component i of the interpolant at the step fraction s ∈ [0, 1].
    pub(super) fn interp(&self, s: f64, i: usize) -> f64 {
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
pub(super) fn clearance_extremum(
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

/// The smallest value over s ∈ [0, 1] of the cubic Hermite interpolant of
/// z2 (values `z0`, `z1`, slopes `v0`, `v1`, step `tau_s`), m.
fn hermite_min(tau_s: f64, z0: f64, v0: f64, z1: f64, v1: f64) -> f64 {
    let dz = z1 - z0;
    let a3 = -2.0 * dz + tau_s * (v0 + v1);
    let a2 = 3.0 * dz - tau_s * (2.0 * v0 + v1);
    let a1 = tau_s * v0;
    let mut m = z0.min(z1);
    // Roots of 3a3·s² + 2a2·s + a1 (or of the linear 2a2·s + a1).
    let mut check = |s: f64| {
        if s > 0.0 && s < 1.0 {
            m = m.min(hermite(s, tau_s, z0, v0, z1, v1));
        }
    };
    if a3 == 0.0 {
        if a2 != 0.0 {
            check(-a1 / (2.0 * a2));
        }
    } else {
        let disc = a2 * a2 - 3.0 * a3 * a1;
        if disc >= 0.0 {
            let r = disc.sqrt();
            check((-a2 + r) / (3.0 * a3));
            check((-a2 - r) / (3.0 * a3));
        }
    }
    m
}

impl Model<'_> {
    /// One trial step of the configured method of size `tau_s` from
    /// `(t, y)`: writes `y1` and the error estimate `err`, returns the
    /// scaled error norm (≤ 1: accept).
    ///
    /// The step is taken on the awake particles; if the z2 it visits (the
    /// stage values and the interpolant over the step, with a relative
    /// rounding margin) reaches an asleep particle's zero-force height,
    /// those particles are woken (patching `f0`, `lin0`) and the step is
    /// retaken, so the accepted step is the one all particles would give.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn trial_step(
        &mut self,
        t: f64,
        tau_s: f64,
        y: &[f64],
        f0: &mut [f64],
        lin0: &mut Linearisation,
        work: &mut StepWork,
        y1: &mut [f64],
        err: &mut [f64],
    ) -> f64 {
        loop {
            let idx = std::mem::take(&mut self.state_idx);
            work.step(
                t,
                tau_s,
                &idx,
                y,
                f0,
                &lin0.jac,
                y1,
                err,
                |s, tt, yy, dd| self.stage_rhs(s, tt, yy, dd),
            );
            self.state_idx = idx;
            let z_low = || {
                let z = hermite_min(tau_s, y[0], y[1], y1[0], y1[1]).min(work.stage_z2_min_m());
                z - (1e-9 * z.abs() + 1e-12)
            };
            if self.free_positional {
                self.last_z_low_m = z_low();
            }
            let tallest = self.tallest_sleeper_m();
            if tallest == f64::NEG_INFINITY {
                break;
            }
            let z_low = z_low();
            // NaN: the step fails anyway (error norm ∞), nothing to wake.
            if !(z_low <= tallest) || !self.wake_down_to(z_low, t, y, f0, lin0) {
                break;
            }
        }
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
    pub(super) fn first_event_in_step(
        &mut self,
        k: usize,
        ends: &StepEnds,
        c0: f64,
        c1: f64,
    ) -> Option<f64> {
        let motion = self.slots[k].st.motion;
        if self.slots[k].pending.is_some() || (motion != Motion::Held && !self.cfg.effects.rolling)
        {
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
        if let Some(tr) = self.slots[k].transit.filter(|tr| !tr.enters) {
            // An exit inside the step: past it the clearance is frozen (no
            // event), so the end value says nothing; test the exit point.
            let s_e = (tr.t_e - t) / tau;
            if s_e > 0.0 && s_e < 1.0 {
                let (c, fired) = self.event_state(k, tr.t_e, ends.interp(s_e, 0), 0.0);
                if fired {
                    hi = Some((s_e, margin(c)));
                }
            }
        }
        if let Some((s, c_model)) =
            clearance_extremum(sign, tau, z0, ends.f0[0], z1, ends.f1[0], c0, c1)
        {
            if fires(c_model) && hi.is_none_or(|(s_hi, _)| s < s_hi) {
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
    pub(super) fn event_and_update(
        &mut self,
        k: usize,
        t: f64,
        y: &mut [f64],
        f: &mut [f64],
        lin: &mut Linearisation,
    ) {
        if self.slots[k].st.motion == Motion::Held {
            self.release_held(k, t, y);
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

    /// Makes slot k's contact flip at `t_e`, located on the step `ends`
    /// (ending at `t1`), pending in that step ([`PendingFlip`]): a single
    /// particle's and a statistical sample particle's alike (docs/model.md
    /// §5.5: every member turns with its body). The state after the flip is
    /// the one [`Self::flip_contact`] would give at `t_e` (anchored there,
    /// with the same wrong-side hysteresis). Returns false, with nothing
    /// pending, when the flip must end the step instead: a held slot, or
    /// one whose next positional event under the new motion falls inside
    /// the step (a release speeds it up).
    pub(super) fn set_pending(&mut self, k: usize, t_e: f64, ends: &StepEnds, t1: f64) -> bool {
        // A flip before an exit taken inside the step changes the exit.
        let transit = self.slots[k].transit;
        if transit.is_some_and(|tr| !tr.enters) {
            return false;
        }
        let pre = &self.slots[k].st;
        let to = match pre.motion {
            Motion::Carried => Motion::Rolling,
            Motion::Rolling => Motion::Carried,
            Motion::Held => return false,
        };
        let s = ((t_e - ends.t0_s) / ends.tau_s).clamp(0.0, 1.0);
        let (z_e, v_e) = (ends.interp(s, 0), ends.interp(s, 1));
        let phi_e = if pre.motion == Motion::Rolling {
            ends.interp(s, 3 + k)
        } else {
            0.0
        };
        let mut post = self.reanchored(pre, t_e, phi_e, to);
        // After an entry inside the step (before t_e: no event is located
        // off the footprint) the particle is in the entered interval.
        if transit.is_some() {
            post.in_footprint = true;
        }
        if self.positional_by(k, &post, t_e, t1) {
            return false;
        }
        let slot = &self.slots[k];
        let grains: Vec<Grain> = (0..slot.n_grains()).map(|i| slot.grain(i)).collect();
        let (post_grains, post_h0_m) =
            self.flipped_grains(pre, &grains, slot.h0_m, &post, t_e, phi_e);
        let phi = if to == Motion::Rolling {
            let rate = self.omega_l * post.rho_m / local_gap_m(&self.tri, &post, t_e, z_e);
            PendingPhi::RollingAfter {
                rate_te_per_s: rate,
            }
        } else {
            let i = 3 + k;
            PendingPhi::RollingBefore {
                t0_s: ends.t0_s,
                tau_s: ends.tau_s,
                ends: [ends.y0[i], ends.f0[i], ends.y1[i], ends.f1[i]],
            }
        };
        self.slots[k].pending = Some(Box::new(PendingFlip {
            t_e,
            post,
            post_grains,
            post_h0_m,
            phi,
            back: None,
        }));
        self.pending.push(k);
        // Clearance on the wrong side for the new motion type, as in
        // `flip_contact`.
        let p = self.particle_force(k, t_e, z_e, v_e, 0.0);
        let wrong_m = if to == Motion::Rolling {
            p.clearance_m.max(0.0)
        } else {
            (-p.clearance_m).max(0.0)
        };
        let pf = self.slots[k].pending.as_deref_mut().expect("just set");
        pf.post.hysteresis_m = switch_threshold_m(to) + 2.0 * wrong_m;
        true
    }

    /// Drops every pending flip (the step is rejected or ends at an event).
    pub(super) fn clear_pending(&mut self) {
        for k in std::mem::take(&mut self.pending) {
            self.slots[k].pending = None;
        }
    }

    /// `from` re-anchored at time `t` (rolled by `phi`, rad) in the motion
    /// `to`: the state after a flip at `t`.
    fn reanchored(&self, from: &ParticleState, t: f64, phi: f64, to: Motion) -> ParticleState {
        let mut post = from.clone();
        post.rot_anchor = from.rotation(t, phi);
        post.theta_anchor_rad = from.theta_rad(t);
        post.t_anchor_s = t;
        post.motion = to;
        post.omega_pos_rad_per_s = if to == Motion::Rolling {
            0.5 * self.omega_l
        } else {
            self.omega_l
        };
        post
    }

    /// Whether slot k's next positional event in the state `post` (from
    /// time `t`) falls by the step end `t1`: a flip that moves it there
    /// must end the step instead.
    fn positional_by(&self, k: usize, post: &ParticleState, t: f64, t1: f64) -> bool {
        let slot = &self.slots[k];
        // After an entry inside the step the particle is in the entered interval.
        let (current, next_interval) = if slot.transit.is_some() {
            (Some(slot.next_interval), slot.next_interval + 1)
        } else {
            (slot.current, slot.next_interval)
        };
        let (t_pos, _) =
            next_positional(post, current, next_interval, self.sector.theta_max_rad, t);
        t_pos <= t1 + 1e-13 * (1.0 + t1)
    }

    /// The `grains` of a slot in state `from`, anchored at the flip time
    /// `t` (rolled by `phi`) for the state `post`; carried after the flip,
    /// each with the interpolant of its orientation there (as `set_motion`
    /// gives). Returns them with the slot's h*(0) after the flip
    /// (`rolling_h0_m` when it rolls, the tallest grain's when carried).
    fn flipped_grains(
        &self,
        from: &ParticleState,
        grains: &[Grain],
        rolling_h0_m: f64,
        post: &ParticleState,
        t: f64,
        phi: f64,
    ) -> (Vec<Grain>, f64) {
        let carried = post.motion == Motion::Carried;
        let mut h0_m = if carried {
            f64::NEG_INFINITY
        } else {
            rolling_h0_m
        };
        let out = grains
            .iter()
            .map(|g0| {
                let mut g = *g0;
                g.rot_anchor = from.rotation_of(&g0.rot_anchor, t, phi);
                if carried {
                    let table = self.kinds[g.kind].table.scaled(g.scale);
                    g.ip =
                        table.interpolant(&post.r_body_of(&g.rot_anchor, 0.0), &mut g.facet_hint);
                    g.h0_m = table.table().curve(g.ip).h0_m();
                    h0_m = h0_m.max(g.h0_m);
                }
                g
            })
            .collect();
        (out, h0_m)
    }

    /// Whether a pending flip's particle would flip back by the end of
    /// the step: its clearance at t1 (`lin1`) is past the threshold of its
    /// motion after the flip (after its release, when the spell has one).
    pub(super) fn pending_flips_back(&self, lin1: &Linearisation) -> bool {
        self.pending
            .iter()
            .any(|&k| self.pending_flips_back_k(k, lin1))
    }

    fn pending_flips_back_k(&self, k: usize, lin1: &Linearisation) -> bool {
        let p = self.slots[k].pending.as_deref().expect("pending");
        let st = p.back.as_ref().map_or(&p.post, |b| &b.post);
        let c = lin1.clearance_m[k];
        match st.motion {
            Motion::Carried => c < -st.hysteresis_m,
            _ => c > st.hysteresis_m,
        }
    }

    /// Ends inside the step the spells of the pending flips whose particle
    /// would flip back by the end of the retaken step `ends` (ending at
    /// `t1`, clearances `lin1` there): the time of the flip back is the
    /// root of the clearance against the threshold of the motion after the
    /// pending flip, bisected on the step's interpolant from that flip, and
    /// the particle takes the other motion after it ([`FlipBack`]: carried
    /// after a rolling spell, rolling after a carried one), anchored there
    /// as [`Self::flip_contact`] would anchor it. Returns false when a
    /// particle flips back otherwise: a spell whose flip back flips back
    /// again, a held particle, or a flip back whose next positional event
    /// falls inside the step.
    pub(super) fn set_pending_backs(
        &mut self,
        ends: &StepEnds,
        t1: f64,
        lin1: &Linearisation,
    ) -> bool {
        let back: Vec<usize> = self
            .pending
            .iter()
            .copied()
            .filter(|&k| self.pending_flips_back_k(k, lin1))
            .collect();
        for &k in &back {
            let p = self.slots[k].pending.as_deref().expect("pending");
            if p.back.is_some() || p.post.motion == Motion::Held {
                return false;
            }
        }
        for k in back {
            let (t_e, hyst, rolled) = {
                let p = self.slots[k].pending.as_deref().expect("pending");
                (p.t_e, p.post.hysteresis_m, p.post.motion == Motion::Rolling)
            };
            // Past the threshold of the motion after the pending flip.
            let fired = |m: &mut Model, t: f64| {
                let s = ((t - ends.t0_s) / ends.tau_s).clamp(0.0, 1.0);
                let (z, v) = (ends.interp(s, 0), ends.interp(s, 1));
                let c = m.particle_force(k, t, z, v, 0.0).clearance_m;
                if rolled {
                    c > hyst
                } else {
                    c < -hyst
                }
            };
            // Flips back somewhere in (t_e, t1]: bisect to 1e-13 s.
            let (mut lo, mut hi) = (t_e, t1);
            while hi - lo > 1e-13 * (1.0 + t1) {
                let mid = 0.5 * (lo + hi);
                if fired(self, mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            let t_b = hi;
            if t_b >= t1 - 1e-13 * (1.0 + t1) {
                return false;
            }
            let s = ((t_b - ends.t0_s) / ends.tau_s).clamp(0.0, 1.0);
            let z_b = ends.interp(s, 0);
            let v_b = ends.interp(s, 1);
            let slot = &self.slots[k];
            let p = slot.pending.as_deref().expect("pending");
            let h_b = local_gap_m(&self.tri, &p.post, t_b, z_b);
            let phi_b = match p.rate_after() {
                Some(rate) => 0.5 * (t_b - t_e) * (rate + self.omega_l * p.post.rho_m / h_b),
                None => 0.0,
            };
            let to = if rolled {
                Motion::Carried
            } else {
                Motion::Rolling
            };
            let post = self.reanchored(&p.post, t_b, phi_b, to);
            if self.positional_by(k, &post, t_b, t1) {
                return false;
            }
            let (post_grains, post_h0_m) =
                self.flipped_grains(&p.post, &p.post_grains, p.post_h0_m, &post, t_b, phi_b);
            let rate_tb_per_s = (to == Motion::Rolling)
                .then(|| self.omega_l * post.rho_m / local_gap_m(&self.tri, &post, t_b, z_b));
            let pf = self.slots[k].pending.as_deref_mut().expect("pending");
            pf.back = Some(FlipBack {
                t_b,
                post,
                post_grains,
                post_h0_m,
                rate_tb_per_s,
            });
            // Clearance on the wrong side for the new motion, as in
            // `flip_contact`.
            let c = self.particle_force(k, t_b, z_b, v_b, 0.0).clearance_m;
            let wrong_m = if to == Motion::Rolling {
                c.max(0.0)
            } else {
                (-c).max(0.0)
            };
            let pf = self.slots[k].pending.as_deref_mut().expect("pending");
            let b = pf.back.as_mut().expect("just set");
            b.post.hysteresis_m = switch_threshold_m(to) + 2.0 * wrong_m;
        }
        true
    }

    /// Applies every pending flip at the end t1 of the accepted step: the
    /// slot takes the state after the flip, its rolling angle at t1 goes
    /// into `y`, and `f`, `lin` at (t1, y) get its rolling-rate entries
    /// (its force and clearance are those the step evaluated at t1).
    pub(super) fn apply_pending(
        &mut self,
        t1: f64,
        y: &mut [f64],
        f: &mut [f64],
        lin: &mut Linearisation,
    ) {
        for k in std::mem::take(&mut self.pending) {
            let p = *self.slots[k].pending.take().expect("pending");
            let phi1 = match p.phi {
                PendingPhi::RollingAfter { rate_te_per_s } => {
                    let h = local_gap_m(&self.tri, &p.post, t1, y[0]);
                    0.5 * (t1 - p.t_e) * (rate_te_per_s + self.omega_l * p.post.rho_m / h)
                }
                PendingPhi::RollingBefore { .. } => 0.0,
            };
            let slot = &mut self.slots[k];
            let spell = p.back.is_some();
            if p.post.motion == Motion::Rolling {
                self.c.contact_onsets += 1;
                self.c.first_contact_t_s.get_or_insert(p.t_e);
            } else {
                self.c.contact_releases += 1;
            }
            let (post, post_grains, post_h0_m, phi1) = match p.back {
                Some(b) => {
                    let phi1 = match b.post.motion {
                        Motion::Rolling => {
                            self.c.contact_onsets += 1;
                            let h = local_gap_m(&self.tri, &b.post, t1, y[0]);
                            b.phi(t1, self.omega_l * b.post.rho_m / h)
                        }
                        _ => {
                            self.c.contact_releases += 1;
                            0.0
                        }
                    };
                    (b.post, b.post_grains, b.post_h0_m, phi1)
                }
                None => (p.post, p.post_grains, p.post_h0_m, phi1),
            };
            slot.st = post;
            for (i, g) in post_grains.iter().enumerate() {
                slot.set_grain(i, g);
            }
            slot.h0_m = post_h0_m;
            let n_flips = if spell { 2 } else { 1 };
            self.c.flips_in_step += n_flips;
            self.c.spells_in_step += u64::from(spell);
            if !slot.members.is_empty() {
                self.c.body_flips_in_step += n_flips;
            }
            y[3 + k] = phi1;
            self.schedule(k, t1);
            let pf = self.particle_force(k, t1, y[0], y[1], phi1);
            f[3 + k] = pf.phi_dot;
            lin.jac.dphi_dz[k] = pf.dphi_dz;
            lin.clearance_m[k] = pf.clearance_m;
        }
        #[cfg(debug_assertions)]
        self.check_patch(t1, y, f, lin);
    }

    /// Debug builds: the patched `f`, `lin` agree with a full evaluation
    /// at (t, y) (to rounding; the counters are left untouched).
    #[cfg(debug_assertions)]
    pub(super) fn check_patch(&mut self, t: f64, y: &[f64], f: &[f64], lin: &Linearisation) {
        let counters = self.c.clone();
        let mut f_full = vec![0.0; f.len()];
        let mut lin_full = Linearisation::new(self.n());
        self.rhs(t, y, &mut f_full, Some(&mut lin_full));
        self.c = counters;
        // |a − b| ≤ 1e-9·(|a| + |b|) + abs.
        let close = |a: f64, b: f64, abs: f64| (a - b).abs() <= 1e-9 * (a.abs() + b.abs()) + abs;
        for &i in &self.state_idx {
            let (a, b) = (f[i], f_full[i]);
            assert!(close(a, b, 1e-12), "patched rhs[{i}] = {a:e}, full {b:e}");
        }
        let (j, jf) = (&lin.jac, &lin_full.jac);
        assert!(close(j.dacc_dz_per_s2, jf.dacc_dz_per_s2, 1e-6));
        assert!(close(j.dacc_dv_per_s, jf.dacc_dv_per_s, 1e-9));
        // The particles the rhs evaluates (an asleep particle's entries
        // are left from before it slept and are not used).
        for &k in self.awake.iter().chain(&self.held) {
            assert!(close(j.dphi_dz[k], jf.dphi_dz[k], 1e-6));
            // Clearances (m) are differences of ~1 mm lengths.
            assert!(
                close(lin.clearance_m[k], lin_full.clearance_m[k], 1e-15),
                "particle {k} at t = {t:e} s: patched clearance {:e} m, full {:e} m ({:?})",
                lin.clearance_m[k],
                lin_full.clearance_m[k],
                self.slots[k].st.motion
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The minimum of the Hermite cubic against dense sampling, on cubics
    /// with interior minima, monotone ones and a straight line.
    #[test]
    fn hermite_min_is_the_minimum_over_the_step() {
        let cases = [
            (1e-3, 4.0e-3, -0.3, 4.0e-3, 0.3),
            (2e-4, 3.9e-3, 0.1, 3.91e-3, -0.2),
            (1e-3, 4.0e-3, 0.01, 4.1e-3, 0.5),
            (1e-3, 4.0e-3, 0.2, 4.0002e-3, 0.2),
            (5e-4, 1.0e-3, -0.05, 0.9e-3, 0.0),
        ];
        for (tau, z0, v0, z1, v1) in cases {
            let dense = (0..=100_000)
                .map(|i| hermite(i as f64 / 1e5, tau, z0, v0, z1, v1))
                .fold(f64::INFINITY, f64::min);
            let m = hermite_min(tau, z0, v0, z1, v1);
            assert!(m <= dense + 1e-18, "{m:e} above the sampled {dense:e}");
            assert!(dense - m < 1e-13, "{m:e} far below the sampled {dense:e}");
        }
    }
}
