//! Output sampling of a run at the uniformly spaced output times.

use super::model::{MemberForce, Model, PForce};
use super::{ParticleSample, TimeSeries};
use crate::dynamics::config::SimConfig;
use crate::dynamics::integrator::hermite;
use crate::dynamics::particles::Motion;

/// Output sampling at the uniformly spaced times.
pub(super) struct Outputs {
    pub(super) dt: f64,
    pub(super) n_out: usize,
    pub(super) next: usize,
    pub(super) stride: usize,
    pub(super) record_histories: bool,
    pub(super) ts: TimeSeries,
    pub(super) histories: Vec<ParticleSample>,
    pub(super) stats_start: usize,
    pub(super) extrapolated_samples: u64,
    pub(super) max_particle_f_load_unweighted_n: f64,
    /// Σ F_N of held particles and of all particles over the output times
    /// of the statistics window, N.
    pub(super) held_force_sum_n: f64,
    pub(super) total_force_sum_n: f64,
    pub(super) yi: Vec<f64>,
    /// Σ F_k per kind at each output time, N (only with several kinds or sizes).
    pub(super) fn_by_kind_n: Vec<Vec<f64>>,
    record_kinds: bool,
    fn_kind_now: Vec<f64>,
    /// Scratch of [`Self::sample_grains`].
    member_buf: Vec<MemberForce>,
}

impl Outputs {
    /// Share of the sampled force carried by held particles.
    pub(super) fn held_force_share(&self) -> f64 {
        if self.total_force_sum_n > 0.0 {
            self.held_force_sum_n / self.total_force_sum_n
        } else {
            0.0
        }
    }

    pub(super) fn new(cfg: &SimConfig, n_out: usize, n_kinds: usize, record_kinds: bool) -> Self {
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
            max_particle_f_load_unweighted_n: 0.0,
            held_force_sum_n: 0.0,
            total_force_sum_n: 0.0,
            yi: vec![0.0; 3 + cfg.n_particles],
            fn_by_kind_n: if record_kinds {
                vec![Vec::with_capacity(n_out); n_kinds]
            } else {
                Vec::new()
            },
            record_kinds,
            fn_kind_now: vec![0.0; n_kinds],
            member_buf: Vec::new(),
        }
    }

    /// Samples every output time in (t0, t1] (and t = 0 on the first call)
    /// on the step's Hermite interpolant.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn sample(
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
            for &i in &model.state_idx {
                self.yi[i] = hermite(s, step, y0[i], f0[i], y1[i], f1[i]);
            }
            let (z2, v) = (self.yi[0], self.yi[1]);
            let mut f_n = 0.0;
            let mut n_loaded = 0u32;
            let record = self.record_histories && self.next.is_multiple_of(self.stride);
            for x in self.fn_kind_now.iter_mut() {
                *x = 0.0;
            }
            // Without histories only the evaluated particles (awake under the
            // footprint or held) contribute; the others add exact zeros to
            // every sum (an asleep particle is carried and below the gap over
            // the whole step), so both loops give the same numbers.
            let n_loop = if record {
                model.n()
            } else {
                model.listed.len()
            };
            for j in 0..n_loop {
                let k = if record { j } else { model.listed[j] };
                let active =
                    model.slots[k].st.in_footprint || model.slots[k].st.motion == Motion::Held;
                // A particle off the footprint or asleep is carried: its
                // rolling angle is unused.
                let phi = if active && !model.slots[k].asleep {
                    self.yi[3 + k]
                } else {
                    0.0
                };
                let (df, dn) = self.sample_grains(model, k, to, z2, v, phi, active, record);
                f_n += df;
                n_loaded += dn;
            }
            self.ts.t_s.push(to);
            self.ts.h0_m.push(z2);
            self.ts.h0dot_m_per_s.push(v);
            self.ts.fn_n.push(f_n);
            if self.record_kinds {
                for (series, &x) in self.fn_by_kind_n.iter_mut().zip(&self.fn_kind_now) {
                    series.push(x);
                }
            }
            self.ts.n_loaded.push(n_loaded);
            self.ts.impulse_n_s.push(self.yi[2]);
            self.next += 1;
        }
    }

    /// The output sample of slot k at time `to`: every grain (the
    /// particle, or every member of a sample particle, docs/model.md §5.5)
    /// is reported as a particle of its own (its index, kind, size,
    /// orientation, force and Δz2) at the slot's angle about the disc axis
    /// on its own radius (where its imprint is stamped). Returns the slot's
    /// force, N, and its number of loaded grains.
    #[allow(clippy::too_many_arguments)]
    fn sample_grains(
        &mut self,
        model: &mut Model,
        k: usize,
        to: f64,
        z2: f64,
        v: f64,
        phi: f64,
        active: bool,
        record: bool,
    ) -> (f64, u32) {
        let mut each = std::mem::take(&mut self.member_buf);
        let p = if active {
            model.grain_forces(k, to, z2, v, phi, Some(&mut each))
        } else {
            each.clear();
            each.resize(model.slots[k].n_grains(), MemberForce::default());
            PForce::default()
        };
        let held = model.slots[k].st.motion == Motion::Held;
        if self.next >= self.stats_start {
            self.total_force_sum_n += p.f_n;
            if held {
                self.held_force_sum_n += p.f_n;
            }
        }
        let mut n_loaded = 0;
        for (i, mf) in each.iter().enumerate() {
            let (st, phi, g) = model.grain_at(k, i, to, z2, phi);
            self.fn_kind_now[g.kind] += mf.f_n;
            if mf.f_load_n > 0.0 {
                n_loaded += 1;
            }
            if mf.extrapolated {
                self.extrapolated_samples += 1;
            }
            self.max_particle_f_load_unweighted_n =
                self.max_particle_f_load_unweighted_n.max(mf.f_load_n);
            if record {
                let (particle, rho_m) = model.slots[k].grain_particle(k, i);
                let [x, yk] = model.tri.position_m(rho_m, st.theta_rad(to));
                let r = st.r_body_of(&g.rot_anchor, phi);
                self.histories.push(ParticleSample {
                    kind: g.kind,
                    scale: g.scale,
                    t_s: to,
                    particle,
                    x_m: x,
                    y_m: yk,
                    r_body: [r.x, r.y, r.z],
                    rot_body_to_world: st.rotation_of(&g.rot_anchor, to, phi),
                    lambda: st.motion.lambda(),
                    f_n: mf.f_n,
                    f_load_n: mf.f_load_n,
                    dz2_m: mf.dz2_m,
                });
            }
        }
        self.member_buf = each;
        (p.f_n, n_loaded)
    }
}
