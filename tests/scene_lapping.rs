//! The lapping scene `scenes/lapping-f230.toml` (docs/validation/lapping-scene.md)
//! on the shipped FE libraries, shortened (fewer grains, a few mm of
//! travel, no topography): the specimen settles on the grains (mean F_N ≈
//! F_g after the settling travel), the kinds' counts honour the number
//! fractions, their forces sum to F_N, and the drawn sizes are the F230
//! grit's.

use std::path::Path;
use tribo::particle::size::{fepa_grit, LOGNORMAL_CLAMP_SIGMA};
use tribo::scene::pipeline::{run_scene, RunOptions};
use tribo::scene::{Effect, Scene};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn lapping_scene_shortened_keeps_its_invariants() {
    let mut s = Scene::load(&repo().join("scenes/lapping-f230.toml")).unwrap();
    assert_eq!(s.particles.len(), 2);
    assert_eq!(s.operating.n_particles, 5_000);
    s.operating.n_particles = 1500;
    s.operating.travel_m = 0.02;
    s.operating.settle_travel_m = 0.008;
    s.effects.remove(Effect::Topography);
    s.effects.remove(Effect::Plots);
    let out = tempfile::tempdir().unwrap();
    let opts = RunOptions {
        root: repo().to_owned(),
        ..RunOptions::default()
    };
    let sphere_lib = repo().join("results/sphere-1500um/draft-dolfinx/library.json");
    let sphere_before = std::fs::read(&sphere_lib).unwrap();
    let run = run_scene(&s, out.path(), &opts).unwrap();
    assert!(!run.library_analytic, "{}", run.library_label);
    // Resolving the shipped sphere library from its cached jobs rebuilds
    // the same library and leaves the tracked file as it is.
    assert!(
        std::fs::read(&sphere_lib).unwrap() == sphere_before,
        "running the scene rewrote {}",
        sphere_lib.display()
    );

    // Mean F_N ≈ F_g once the specimen has settled (3 kg on the grains).
    let ts = &run.sim.timeseries;
    let i0 = run.sim.stats_start_index;
    let w = &ts.fn_n[i0..];
    let mean_fn = w.iter().sum::<f64>() / w.len() as f64;
    let fg = s.operating.f_g_n;
    assert!(
        (mean_fn / fg - 1.0).abs() < 0.05,
        "mean F_N {mean_fn} N against F_g {fg} N"
    );
    // The specimen rests on the grains: never lifted off after settling.
    assert!(w.iter().all(|&f| f > 0.0), "free flight after settling");
    let h0 = &ts.h0_m[i0..];
    let d_max = 53e-6 * (LOGNORMAL_CLAMP_SIGMA * 0.15f64).exp();
    assert!(
        h0.iter().all(|&h| h > 0.0 && h < 1.5 * d_max),
        "h0 outside (0, 1.5·d_max)"
    );

    let m = run.sim.mixture.as_ref().expect("two kinds");
    let n = s.operating.n_particles;
    for (k, spec) in m.kinds.iter().zip(&s.particles) {
        // Largest-remainder counts: the fractions hold to 1/n.
        assert!(
            (k.n_particles as f64 / n as f64 - spec.fraction).abs() <= 1.0 / n as f64,
            "{}: {} of {n}",
            k.name,
            k.n_particles
        );
        // Drawn sizes: log-normal about the F230 d50 with sigma 0.15,
        // clamped at ±4 sigma.
        let d50 = fepa_grit("F230").unwrap().d50_m;
        let st = &k.drawn_sizes;
        assert!(st.n >= k.n_particles as u64, "{}", k.name);
        assert!(
            (st.geometric_mean_m / d50 - 1.0).abs() < 0.02,
            "{}: geometric mean {} m",
            k.name,
            st.geometric_mean_m
        );
        assert!(
            (st.sigma_ln - 0.15).abs() < 0.015,
            "{}: {}",
            k.name,
            st.sigma_ln
        );
        let lim = (LOGNORMAL_CLAMP_SIGMA * 0.15f64).exp();
        assert!(st.min_m >= d50 / lim * (1.0 - 1e-12) && st.max_m <= d50 * lim * (1.0 + 1e-12));
    }
    assert_eq!(
        m.particle_kind.iter().filter(|&&k| k == 0).count(),
        m.kinds[0].n_particles
    );
    // The kinds' forces sum to F_N at every output time.
    for (j, &f) in ts.fn_n.iter().enumerate() {
        let sum: f64 = m.fn_by_kind_n.iter().map(|k| k[j]).sum();
        assert!(
            (sum - f).abs() <= 1e-9 * f.max(1.0),
            "t index {j}: {sum} vs {f}"
        );
    }
}
