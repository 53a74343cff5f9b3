//! A scene's stage configurations (dynamics, topography), its JSON form
//! and the paper's test table.

use super::{Effect, Scene};

impl Scene {
    /// The dynamics parameters of this scene (docs/model.md §2). The effects map
    /// one to one onto [`crate::dynamics::Effects`]; `topography` also
    /// switches on the per-particle histories, because the tracks come from
    /// them.
    #[allow(clippy::needless_update)]
    pub fn sim_config(&self) -> crate::dynamics::SimConfig {
        let e = &self.effects;
        let t = &self.tribometer;
        let o = &self.operating;
        let i = &self.integrator;
        crate::dynamics::SimConfig {
            n_particles: o.n_particles,
            v_t_m_per_s: o.v_t_m_per_s,
            f_g_n: o.f_g_n,
            travel_m: o.travel_m,
            seed: self.seed,
            rtol: i.rtol,
            h0_initial_m: t.h0_initial_m,
            h0dot_initial_m_per_s: 0.0,
            gravity_m_per_s2: t.gravity_m_per_s2,
            disc_centre_m: t.disc_centre_m,
            disc_reference_radius_m: t.disc_reference_radius_m,
            specimen_length_y_m: t.specimen_length_y_m,
            specimen_width_x_m: t.specimen_width_x_m,
            chamfer_width_m: t.chamfer_width_m,
            chamfer_angle_deg: t.chamfer_angle_deg,
            sector_r_min_m: t.sector_r_min_m,
            sector_r_max_m: t.sector_r_max_m,
            sector_theta_min_rad: t.sector_theta_min_rad,
            sector_theta_max_rad: t.sector_theta_max_rad,
            output_dt_s: i.output_dt_s,
            history_stride: i.history_stride,
            settle_travel_m: o.settle_travel_m,
            max_step_s: i.max_step_s,
            event_steps: i.event_steps,
            method: i.method,
            effects: crate::dynamics::Effects {
                load_unload_weighting: e.contains(Effect::LoadUnload),
                rolling: e.contains(Effect::Rolling),
                chamfers: e.contains(Effect::Chamfers),
                inlet_restraint: e.contains(Effect::InletRestraint),
                reentry_redraw: e.contains(Effect::ReentryRedraw),
                initial_overlap_redraw: e.contains(Effect::InitialRedraw),
                particle_histories: e.contains(Effect::ParticleHistories)
                    || e.contains(Effect::Topography),
                inlet_hold_load: self.inlet_hold_load,
            },
            sanity: self.sanity,
            sample_size: i.sample_size,
            // Fields the scene does not set (the dynamics stage may add
            // some) keep the dynamics defaults.
            ..Default::default()
        }
    }

    /// The topography grid of this scene (footprint = the specimen's).
    pub fn topography_config(&self) -> crate::topography::TopographyConfig {
        crate::topography::TopographyConfig {
            resolution_m: self.topography.resolution_m,
            footprint_x_m: self.tribometer.specimen_width_x_m,
            footprint_y_m: self.tribometer.specimen_length_y_m,
            substep_fraction: self.topography.substep_fraction,
            ..Default::default()
        }
    }

    /// A JSON value of the whole scene (for summaries and reports).
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::json!({
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "effects": self.effects.names(),
            "inlet_hold_load": self.inlet_hold_load,
            "particle": self.particle,
            "materials": self.materials,
            "fe": self.fe,
            "curves": self.curves,
            "tribometer": self.tribometer,
            "operating": self.operating,
            "integrator": self.integrator,
            "topography": self.topography,
            "sanity": self.sanity,
        });
        if !self.particles.is_empty() {
            v["particles"] = serde_json::json!(self.particles);
        }
        v
    }

    /// The interpolation mode of the run: `[curves] interpolation` if
    /// given; otherwise `paper` for a sphere and `exact_height` for every
    /// other particle. Why: the exact-height mode removes the largest error
    /// of an interpolated library, its zero-force height between support
    /// orientations (4 % of h_p mean for the shipped library against direct
    /// FE runs, docs/validation/exact-height.md), at a small cost; a
    /// sphere's isotropic library already has h*(0) = 2R exactly, which its
    /// tessellated hull would only approximate. The paper's scenes
    /// ([`Scene::paper_test`], scenes/paper-test-*.toml) say `paper`.
    pub fn interpolation_mode(&self) -> crate::curves::eval::InterpolationMode {
        use crate::curves::eval::InterpolationMode;
        self.curves
            .interpolation
            .unwrap_or(match self.particle.kind {
                super::ParticleKind::Sphere => InterpolationMode::Paper,
                _ => InterpolationMode::ExactHeight,
            })
    }

    /// The paper's test `k` (1…13) of docs/model.md §2.5 with the full model, the
    /// paper's interpolation and the default geometry: n_p, v_T, F_g from
    /// the table, s = 0.5 m.
    pub fn paper_test(k: usize) -> Option<Scene> {
        let (n_p, v_t, f_g) = *PAPER_TESTS.get(k.checked_sub(1)?)?;
        let mut s = Scene {
            name: format!("paper-test-{k:02}"),
            description: format!(
                "The paper's test {k} (docs/model.md §2.5): n_p = {n_p}, v_T = {v_t} m/s, F_g = {f_g} N, s = 0.5 m"
            ),
            ..Scene::default()
        };
        s.operating.n_particles = n_p;
        s.operating.v_t_m_per_s = v_t;
        s.operating.f_g_n = f_g;
        s.operating.travel_m = 0.5;
        s.curves.interpolation = Some(crate::curves::eval::InterpolationMode::Paper);
        Some(s)
    }
}

/// docs/model.md §2.5: (n_p, v_T in m/s, F_g in N) of tests 1…13.
pub const PAPER_TESTS: [(usize, f64, f64); 13] = [
    (30, 0.12, 300.0),
    (10, 0.12, 300.0),
    (20, 0.12, 300.0),
    (40, 0.12, 300.0),
    (50, 0.12, 300.0),
    (10, 0.04, 300.0),
    (10, 0.08, 300.0),
    (10, 0.16, 300.0),
    (10, 0.20, 300.0),
    (10, 0.12, 100.0),
    (10, 0.12, 200.0),
    (10, 0.12, 400.0),
    (10, 0.12, 500.0),
];
