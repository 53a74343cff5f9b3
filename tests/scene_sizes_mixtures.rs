//! Grain size distributions and shape mixtures in scenes (docs/model.md
//! §5.2, §5.3), on analytic libraries (labelled analytic, never FE):
//! * a one-kind `[[particles]]` scene is the plain scene, byte for byte;
//! * a two-kind mixture: the per-kind force series sum to F_N at every
//!   output time, the per-kind mean shares sum to 1, the kinds' counts
//!   honour the number fractions, outputs name the kinds;
//! * a log-normal size distribution: the drawn sizes have the asked median
//!   and spread, every grain's scale is recorded, re-entry redraws;
//! * bad distributions and fractions give one clear error naming the key.

use std::path::Path;
use tribo::dynamics::assign_kinds;
use tribo::scene::pipeline::{run_scene, RunOptions};
use tribo::scene::{Effect, KindSpec, ParticleKind, Scene, SizeDistributionKind, SizeSpec};

/// A short run on the analytic library: 12 particles, 40 mm of travel.
fn short_scene() -> Scene {
    let mut s = Scene::paper_test(2).unwrap();
    s.name = "short".into();
    s.curves.library = Some("analytic".into());
    s.operating.n_particles = 12;
    s.operating.travel_m = 0.04;
    s.topography.resolution_m = 100e-6;
    s
}

fn opts(root: &Path) -> RunOptions {
    RunOptions {
        root: root.to_owned(),
        ..RunOptions::default()
    }
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn one_kind_mixture_is_the_plain_scene() {
    let plain = short_scene();
    let mut mixed = short_scene();
    mixed.particles = vec![KindSpec {
        name: Some("rock".into()),
        kind: ParticleKind::Example,
        fraction: 1.0,
        ..Default::default()
    }];
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let ra = run_scene(&plain, a.path(), &opts(a.path())).unwrap();
    let rb = run_scene(&mixed, b.path(), &opts(b.path())).unwrap();
    assert_eq!(ra.sim.timeseries.fn_n, rb.sim.timeseries.fn_n);
    assert_eq!(ra.sim.timeseries.h0_m, rb.sim.timeseries.h0_m);
    assert!(rb.sim.mixture.is_none());
    for f in ["timeseries.csv", "summary.json"] {
        assert_eq!(
            std::fs::read(a.path().join(f)).unwrap(),
            std::fs::read(b.path().join(f)).unwrap(),
            "{f} differs"
        );
    }
}

#[test]
fn two_kind_mixture_reports_per_kind_and_in_total() {
    let mut s = short_scene();
    s.operating.n_particles = 20;
    s.effects.insert(Effect::ParticleHistories);
    s.effects.insert(Effect::Plots);
    s.particles = vec![
        KindSpec {
            name: Some("rock".into()),
            kind: ParticleKind::Example,
            fraction: 0.7,
            ..Default::default()
        },
        KindSpec {
            name: Some("ball".into()),
            kind: ParticleKind::Sphere,
            radius_m: Some(1.9e-3),
            fraction: 0.3,
            ..Default::default()
        },
    ];
    let dir = tempfile::tempdir().unwrap();
    let r = run_scene(&s, dir.path(), &opts(dir.path())).unwrap();
    let m = r.sim.mixture.as_ref().expect("per-kind results");
    assert_eq!(m.kinds[0].n_particles, 14);
    assert_eq!(m.kinds[1].n_particles, 6);
    // Per-kind force series sum to F_N at every output time.
    let ts = &r.sim.timeseries;
    for j in 0..ts.fn_n.len() {
        let sum: f64 = m.fn_by_kind_n.iter().map(|f| f[j]).sum();
        assert!(
            (sum - ts.fn_n[j]).abs() <= 1e-9 * ts.fn_n[j].max(1.0),
            "t = {}: {sum} vs {}",
            ts.t_s[j],
            ts.fn_n[j]
        );
    }
    // Both kinds carried load, and the histories name each particle's kind.
    assert!(m.fn_by_kind_n.iter().all(|f| f.iter().any(|&x| x > 0.0)));
    for h in &r.sim.histories {
        assert_eq!(h.kind, m.particle_kind[h.particle]);
        assert_eq!(h.scale, 1.0);
    }
    let summary = read_json(&dir.path().join("summary.json"));
    let kinds = summary["kinds"].as_array().unwrap();
    let share: f64 = kinds.iter().map(|k| k["fn_share"].as_f64().unwrap()).sum();
    assert!((share - 1.0).abs() < 1e-12, "shares sum to {share}");
    let mean: f64 = kinds.iter().map(|k| k["mean_fn_n"].as_f64().unwrap()).sum();
    let total = summary["fn_n"]["mean"].as_f64().unwrap();
    assert!((mean - total).abs() <= 1e-9 * total, "{mean} vs {total}");
    let csv = std::fs::read_to_string(dir.path().join("timeseries.csv")).unwrap();
    assert!(csv.starts_with("t_s,h0_m,h0dot_m_per_s,fn_n,n_loaded,fn_rock_n,fn_ball_n\n"));
    let scene_summary = read_json(&dir.path().join("scene-summary.json"));
    assert_eq!(scene_summary["kinds"][1]["name"], "ball");
    assert_eq!(scene_summary["kinds"][1]["analytic"], true);
    assert!(dir.path().join("timeseries.png").exists());
    let meta = read_json(&dir.path().join("particles.json"));
    let cols = meta["columns"].as_array().unwrap();
    assert_eq!(cols[cols.len() - 2], "kind");
    // The scene file round-trips with its kinds.
    let back = Scene::parse(&r.scene.to_toml_string(), "round trip", "short").unwrap();
    assert_eq!(back.particles, s.particles);
}

#[test]
fn kind_counts_honour_the_fractions_for_any_n_and_seed() {
    for n in [1usize, 7, 30, 101, 1000] {
        for seed in 0..5u64 {
            let f = [0.5, 0.3, 0.2];
            let k = assign_kinds(n, &f, seed);
            assert_eq!(k.len(), n);
            for (i, fi) in f.iter().enumerate() {
                let c = k.iter().filter(|&&x| x == i).count() as f64;
                assert!((c - fi * n as f64).abs() <= 1.0, "n={n} kind {i}: {c}");
            }
        }
    }
    // The order is drawn: two seeds give different arrangements.
    assert_ne!(
        assign_kinds(30, &[0.5, 0.5], 1),
        assign_kinds(30, &[0.5, 0.5], 2)
    );
    assert!(assign_kinds(9, &[1.0], 3).iter().all(|&x| x == 0));
}

#[test]
fn lognormal_sizes_are_drawn_recorded_and_stamped() {
    let mut s = short_scene();
    s.effects.insert(Effect::ParticleHistories);
    s.effects.insert(Effect::Topography);
    s.operating.travel_m = 0.08;
    // The example's equivalent-volume diameter is ≈ 3.2 mm: grains around 80 %.
    let d_ref = tribo::particle::size::equivalent_volume_diameter_m(
        tribo::particle::Particle::builtin_example().volume_m3(),
    );
    s.particle.size = Some(SizeSpec {
        distribution: SizeDistributionKind::Lognormal,
        d50_m: Some(0.8 * d_ref),
        sigma: Some(0.1),
        ..Default::default()
    });
    let dir = tempfile::tempdir().unwrap();
    let r = run_scene(&s, dir.path(), &opts(dir.path())).unwrap();
    let m = r.sim.mixture.as_ref().expect("sizes are reported");
    let st = m.kinds[0].drawn_sizes;
    // One draw per particle at t = 0 plus one per re-entry.
    assert_eq!(st.n, 12 + r.sim.counters.reentries);
    let se = 0.1 / (st.n as f64).sqrt();
    assert!(
        (st.geometric_mean_m / (0.8 * d_ref)).ln().abs() < 4.0 * se,
        "{st:?}"
    );
    assert!(st.min_m >= 0.8 * d_ref * (-0.4f64).exp() && st.max_m <= 0.8 * d_ref * 0.4f64.exp());
    // Histories carry each grain's scale; every scale is a drawn size / d_ref.
    let scales: std::collections::BTreeSet<u64> =
        r.sim.histories.iter().map(|h| h.scale.to_bits()).collect();
    assert!(scales.len() >= 12, "{} distinct scales", scales.len());
    for h in &r.sim.histories {
        let d = h.scale * d_ref;
        assert!(d >= st.min_m * (1.0 - 1e-12) && d <= st.max_m * (1.0 + 1e-12));
    }
    let summary = read_json(&dir.path().join("summary.json"));
    assert_eq!(summary["kinds"][0]["size_distribution"], "lognormal");
    let d = r.depth.as_ref().expect("topography");
    assert!(d.max_depth_m().is_finite() && d.max_depth_m() >= 0.0);
}

#[test]
fn bad_distributions_and_fractions_name_the_key() {
    let base = "effects = [\"plasticity\"]\n[curves]\nlibrary = \"analytic\"\n";
    let cases = [
        (
            "[particle.size]\ndistribution = \"lognormal\"\nd50_m = -1e-5\nsigma = 0.2\n",
            "particle.size.d50_m",
        ),
        (
            "[particle.size]\ndistribution = \"lognormal\"\nd50_m = 1e-5\nsigma = 0.0\n",
            "particle.size.sigma",
        ),
        (
            "[particle.size]\ndistribution = \"lognormal\"\nd50_m = 1e-5\n",
            "particle.size.sigma",
        ),
        (
            "[particle.size]\ndistribution = \"table\"\nsizes_m = [1e-5, 2e-5]\ncumulative = [0.0, 0.8]\n",
            "particle.size.cumulative",
        ),
        (
            "[particle.size]\ndistribution = \"grit\"\ngrit = \"F401\"\n",
            "particle.size.grit",
        ),
        (
            "[particle.size]\ndistribution = \"grit\"\ngrit = \"F400\"\nd50_m = 1e-5\n",
            "particle.size.d50_m",
        ),
        (
            "[[particles]]\nkind = \"example\"\nfraction = 0.6\n[[particles]]\nkind = \"sphere\"\nradius_m = 1e-3\nfraction = 0.3\n",
            "particles",
        ),
        (
            "[[particles]]\nkind = \"example\"\nfraction = 0.5\n[[particles]]\nkind = \"sphere\"\nfraction = 0.5\n",
            "particles[1].radius_m",
        ),
        (
            "[[particles]]\nkind = \"example\"\nfraction = 1.0\n[particles.size]\ndistribution = \"lognormal\"\nd50_m = 1e-5\nsigma = -1.0\n",
            "particles[0].size.sigma",
        ),
        (
            "[particle]\nkind = \"example\"\n[[particles]]\nkind = \"example\"\nfraction = 1.0\n",
            "particles",
        ),
    ];
    for (extra, key) in cases {
        let text = format!("{base}{extra}");
        let e = Scene::parse(&text, "t.toml", "t").unwrap_err().to_string();
        assert!(e.contains(key), "expected {key} in: {e}\nscene:\n{text}");
    }
    // A named grit is accepted and records its d50 in the scene file.
    let ok = format!("{base}[particle.size]\ndistribution = \"grit\"\ngrit = \"F400\"\n");
    let s = Scene::parse(&ok, "t.toml", "t").unwrap();
    let d = s
        .particle
        .size
        .as_ref()
        .unwrap()
        .distribution("particle.size")
        .unwrap();
    assert_eq!(d.median_m(), Some(17.3e-6));
}
