//! Statistical sample particles (docs/model.md §5.5): the initial state of
//! the bodies that each carry several particles.

use super::model::{Grain, Member, Model, PosEvent, Slot};
use super::{DynamicsError, EVENT_TOL_M};
use crate::curves::eval::Interpolant;
use crate::dynamics::particles::{
    draw_rotation, sample_radius_eq4, sample_theta_eq4, Motion, ParticleState,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[cfg(test)]
thread_local! {
    /// Tests: build sample-particle bodies even at sample_size = 1 (one
    /// member each), to compare that code path with the exact one.
    static GROUPED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether the sample-particle bodies are built at sample_size = 1 (tests only).
pub(super) fn grouped_for_tests() -> bool {
    #[cfg(test)]
    {
        GROUPED.with(|g| g.get())
    }
    #[cfg(not(test))]
    {
        false
    }
}

impl Model<'_> {
    /// Builds the sample-particle bodies at t = 0 (`y`: the initial state).
    /// Body b carries particles `b·k … min((b+1)·k, n_p) − 1` (k =
    /// `sample_size`); every member draws from its own stream exactly what
    /// its particle draws in the exact run (radius, angle, rotation, size);
    /// the body sits where its first member was drawn and every member
    /// keeps its own radius for its imprint. With the
    /// initial-overlap redraw, every member taller than the gap there
    /// redraws its rotation until the body fits.
    pub(super) fn init_sample_bodies(
        &mut self,
        kind_of: &[usize],
        y: &[f64],
    ) -> Result<(), DynamicsError> {
        let cfg = self.cfg;
        let k_size = cfg.sample_size;
        let sector = self.sector;
        for (b, chunk) in kind_of.chunks(k_size).enumerate() {
            let mut members = Vec::with_capacity(chunk.len());
            let mut lead = (0.0, 0.0);
            for (j, &kind) in chunk.iter().enumerate() {
                let particle = b * k_size + j;
                let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
                rng.set_stream(particle as u64);
                let rho = sample_radius_eq4(&sector, rng.random());
                let theta = sample_theta_eq4(&sector, rng.random());
                if j == 0 {
                    lead = (rho, theta);
                }
                let rot_anchor = draw_rotation(&mut rng);
                let scale = self.kinds[kind].draw_scale(&mut rng);
                if !self.kinds[kind].size.is_single() {
                    self.drawn_sizes_m[kind].push(scale * self.kinds[kind].reference_size_m);
                }
                members.push(Member {
                    particle,
                    rho_m: rho,
                    grain: Grain {
                        kind,
                        scale,
                        rot_anchor,
                        ip: Interpolant {
                            w: [(0, 1.0), (0, 0.0), (0, 0.0)],
                            base_m: 0.0,
                            scale,
                        },
                        h0_m: 0.0,
                        facet_hint: 0,
                        segment_hint: 0,
                    },
                    rng,
                });
            }
            let (rho, theta) = lead;
            let st = ParticleState {
                rho_m: rho,
                theta_anchor_rad: theta,
                t_anchor_s: 0.0,
                omega_pos_rad_per_s: self.omega_l,
                rot_anchor: members[0].grain.rot_anchor,
                motion: Motion::Carried,
                intervals: self.tri.footprint_intervals(rho),
                in_footprint: false,
                next_event_t_s: f64::INFINITY,
                facet_hint: 0,
                segment_hint: 0,
                hysteresis_m: EVENT_TOL_M,
                rng: members[0].rng.clone(),
            };
            self.slots.push(Slot {
                st,
                ip: members[0].grain.ip,
                kind: members[0].grain.kind,
                scale: members[0].grain.scale,
                h0_m: 0.0,
                next_kind: PosEvent::None,
                next_interval: 0,
                current: None,
                asleep: false,
                members,
                pending: None,
                transit: None,
            });
            self.set_motion(b, Motion::Carried);
            self.locate(b, 0.0);
            if self.slots[b].st.in_footprint {
                let [x, yb] = self.tri.position_m(rho, theta);
                let gap = y[0] + self.tri.chamfer_rise_m(yb);
                if cfg.effects.initial_overlap_redraw {
                    let mut attempts = 0;
                    while self.slots[b].h0_m >= gap {
                        attempts += 1;
                        let s = &mut self.slots[b];
                        for m in s.members.iter_mut().filter(|m| m.grain.h0_m >= gap) {
                            if attempts > 100_000 {
                                return Err(DynamicsError::NoFit {
                                    particle: m.particle,
                                    gap_m: gap,
                                    x_m: x,
                                    y_m: yb,
                                    attempts,
                                    h_min_m: self.kinds[m.grain.kind]
                                        .table
                                        .scaled(m.grain.scale)
                                        .min_h0_m(),
                                });
                            }
                            m.grain.rot_anchor = draw_rotation(&mut m.rng);
                            self.c.initial_overlap_redraws += 1;
                        }
                        self.set_motion(b, Motion::Carried);
                    }
                } else if self.slots[b].h0_m > gap && cfg.effects.rolling {
                    self.set_motion(b, Motion::Rolling);
                    self.c.contact_onsets += 1;
                }
            }
            self.schedule(b, 0.0);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::GROUPED;
    use crate::curves::analytic;
    use crate::curves::eval::CurveTable;
    use crate::dynamics::output::{summary, RunProvenance};
    use crate::dynamics::{simulate, EventSteps, SimConfig};

    /// Bodies of one member each run the sample-particle code path
    /// (member initial draws, redraws and outputs); it must give the exact
    /// run bit for bit, in both event modes: under `EventSteps::InStep` a
    /// body's flip stays inside the step exactly as a single particle's.
    #[test]
    fn one_member_bodies_reproduce_the_exact_run_bit_for_bit() {
        let lib = analytic::ellipsoid_library(
            1.06e-3,
            1.6e-3,
            2.45e-3,
            &analytic::default_force_grid_n(),
        )
        .unwrap();
        let table = CurveTable::new(&lib, "analytic ellipsoid").unwrap();
        for event_steps in [EventSteps::Exact, EventSteps::InStep] {
            let cfg = SimConfig {
                n_particles: 12,
                travel_m: 0.06,
                event_steps,
                ..Default::default()
            };
            let exact = simulate(&cfg, &table).unwrap();
            GROUPED.with(|g| g.set(true));
            let grouped = simulate(&cfg, &table);
            GROUPED.with(|g| g.set(false));
            let mut grouped = grouped.unwrap();
            let c = &exact.counters;
            assert!(c.contact_onsets > 0 && c.reentries > 0, "{c:?}");
            // Every in-step flip of the grouped run is a body's.
            assert_eq!(c.body_flips_in_step, 0);
            assert_eq!(
                grouped.counters.body_flips_in_step,
                grouped.counters.flips_in_step
            );
            if event_steps == EventSteps::InStep {
                assert!(c.flips_in_step > 0, "{c:?}");
            } else {
                assert_eq!(c.flips_in_step, 0);
            }
            grouped.counters.body_flips_in_step = 0;
            assert_eq!(exact.counters, grouped.counters, "{event_steps:?}");
            let (a, b) = (&exact.timeseries, &grouped.timeseries);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.h0_m), bits(&b.h0_m));
            assert_eq!(bits(&a.fn_n), bits(&b.fn_n));
            assert_eq!(bits(&a.impulse_n_s), bits(&b.impulse_n_s));
            assert_eq!(a.n_loaded, b.n_loaded);
            assert_eq!(exact.histories, grouped.histories);
            // The summary numbers (all but the wall time) are the same.
            let provenance = RunProvenance {
                library: "analytic ellipsoid".into(),
                library_sha256: String::new(),
                library_source: "analytic".into(),
                library_description: String::new(),
                interpolation: table.mode(),
                seed: cfg.seed,
                tribo_version: String::new(),
                command: String::new(),
            };
            let json = |r: &crate::dynamics::SimResult| {
                let mut s = summary(r, provenance.clone());
                s.wall_time_s = 0.0;
                serde_json::to_string(&s).unwrap()
            };
            assert_eq!(json(&exact), json(&grouped));
        }
    }
}
