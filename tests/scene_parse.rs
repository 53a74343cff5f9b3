//! Scene files: round trip, error positions, the shipped paper scenes.

use std::path::Path;
use tribo::curves::eval::InterpolationMode;
use tribo::scene::{Effect, EffectSet, ParticleKind, Scene, SceneError, PAPER_TESTS};

#[test]
fn round_trip_of_a_non_default_scene_is_exact() {
    let mut s = Scene::paper_test(8).unwrap();
    s.seed = 77;
    s.effects = [Effect::Rolling, Effect::Topography, Effect::LoadUnload]
        .into_iter()
        .collect();
    s.particle.kind = ParticleKind::Sphere;
    s.particle.radius_m = Some(1.25e-3);
    s.materials.specimen.jc_n = 0.35;
    s.fe.extra_pairs = 3;
    s.curves.library = Some("analytic".into());
    s.tribometer.chamfer_width_m = 1.0e-3;
    s.operating.settle_travel_m = 0.01;
    s.integrator.rtol = 3e-6;
    s.topography.resolution_m = 15e-6;
    let text = s.to_toml_string();
    let back = Scene::parse(&text, "<round trip>", "x").unwrap();
    assert_eq!(back, s, "round trip changed the scene:\n{text}");
    // And a second pass writes identical text.
    assert_eq!(back.to_toml_string(), text);
}

#[test]
fn minimal_scene_takes_every_default() {
    let s = Scene::parse("effects = []\n", "m.toml", "m").unwrap();
    assert_eq!(s.name, "m");
    assert_eq!(s.effects, EffectSet::none());
    assert_eq!(s.operating.n_particles, 30);
    assert_eq!(s.materials.disc.yield_stress_pa, 314e6);
    assert_eq!(s.materials.specimen.jc_a_pa, 588e6);
    assert_eq!(s.tribometer.sector_r_max_m, 0.1154);
    assert!((s.operating.duration_s() - 0.5 / 0.12).abs() < 1e-12);
}

#[test]
fn unknown_key_is_named_with_line_and_column() {
    let text = "effects = []\n\n[operating]\nn_particles = 10\n  v_tt_m_s = 0.1\n";
    let e = Scene::parse(text, "bad.toml", "bad").unwrap_err();
    match &e {
        SceneError::Parse {
            line,
            column,
            message,
            ..
        } => {
            assert!(message.contains("v_tt_m_s"), "{message}");
            assert_eq!((*line, *column), (5, 3), "{e}");
        }
        other => panic!("expected a parse error, got {other}"),
    }
    let shown = e.to_string();
    assert!(shown.starts_with("bad.toml:5:3:"), "{shown}");
}

#[test]
fn unknown_top_level_key_is_named_too() {
    let text = "effects = []\nsed = 4\n";
    let e = Scene::parse(text, "bad.toml", "bad").unwrap_err();
    let shown = e.to_string();
    assert!(
        shown.contains("sed") && shown.starts_with("bad.toml:2:1:"),
        "{shown}"
    );
}

#[test]
fn unknown_effect_is_named_with_line_and_column() {
    let text = "seed = 3\neffects = [\"rolling\",\n   \"topograhpy\"]\n";
    let e = Scene::parse(text, "fx.toml", "fx").unwrap_err();
    match &e {
        SceneError::UnknownEffect {
            line, column, name, ..
        } => {
            assert_eq!(name, "topograhpy");
            assert_eq!((*line, *column), (3, 4), "{e}");
        }
        other => panic!("expected an unknown-effect error, got {other}"),
    }
    assert!(e.to_string().contains("fx.toml:3:4"), "{e}");
    assert!(
        e.to_string().contains("topography"),
        "lists the known names: {e}"
    );
}

#[test]
fn wrong_type_and_bad_values_are_errors() {
    let e = Scene::parse("effects = []\n[operating]\nf_g_n = \"heavy\"\n", "t", "t").unwrap_err();
    assert!(matches!(e, SceneError::Parse { line: 3, .. }), "{e}");
    let e = Scene::parse("effects = []\n[operating]\nf_g_n = -3.0\n", "t", "t").unwrap_err();
    assert!(e.to_string().contains("operating.f_g_n"), "{e}");
    let e = Scene::parse("effects = []\n[particle]\nkind = \"sphere\"\n", "t", "t").unwrap_err();
    assert!(e.to_string().contains("radius_m"), "{e}");
    let e = Scene::parse("effects = []\n[fe]\nlevel = \"ultra\"\n", "t", "t").unwrap_err();
    assert!(e.to_string().contains("fe.level"), "{e}");
    let e = Scene::parse("[operating]\nn_particles = 3\n", "t", "t").unwrap_err();
    assert!(
        e.to_string().contains("effects"),
        "effects are required: {e}"
    );
}

#[test]
fn shipped_paper_scenes_carry_the_spec_table() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (i, &(n_p, v_t, f_g)) in PAPER_TESTS.iter().enumerate() {
        let k = i + 1;
        let path = root.join(format!("scenes/paper-test-{k:02}.toml"));
        let s = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.operating.n_particles, n_p, "test {k}");
        assert_eq!(s.operating.v_t_m_per_s, v_t, "test {k}");
        assert_eq!(s.operating.f_g_n, f_g, "test {k}");
        assert_eq!(s.operating.travel_m, 0.5, "test {k}");
        assert_eq!(s.name, format!("paper-test-{k:02}"));
        // The shipped file equals the built-in design point.
        let built_in = Scene::paper_test(k).unwrap();
        assert_eq!(s.operating, built_in.operating, "test {k}");
        // The same physics; a file may ask for more outputs (the main job's
        // test 1 writes the particle histories).
        let physics = |e: &EffectSet| {
            let mut e = e.clone();
            e.remove(Effect::ParticleHistories);
            e
        };
        assert_eq!(physics(&s.effects), physics(&built_in.effects), "test {k}");
        assert_eq!(s.tribometer, built_in.tribometer, "test {k}");
        assert_eq!(s.curves, built_in.curves, "test {k}");
        assert_eq!(s.interpolation_mode(), InterpolationMode::Paper, "test {k}");
    }
    // Table columns as in docs/model.md §2.5.
    let n: Vec<usize> = PAPER_TESTS.iter().map(|t| t.0).collect();
    assert_eq!(n, [30, 10, 20, 40, 50, 10, 10, 10, 10, 10, 10, 10, 10]);
    let v: Vec<f64> = PAPER_TESTS.iter().map(|t| t.1).collect();
    assert_eq!(
        v,
        [0.12, 0.12, 0.12, 0.12, 0.12, 0.04, 0.08, 0.16, 0.20, 0.12, 0.12, 0.12, 0.12]
    );
    let f: Vec<f64> = PAPER_TESTS.iter().map(|t| t.2).collect();
    assert_eq!(
        f,
        [
            300.0, 300.0, 300.0, 300.0, 300.0, 300.0, 300.0, 300.0, 300.0, 100.0, 200.0, 400.0,
            500.0
        ]
    );
}

#[test]
fn example_scene_parses_and_comments_every_key() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("scenes/example.toml");
    let s = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let text = std::fs::read_to_string(&path).unwrap();
    // Every key that the writer emits appears in the example, with a comment line above it.
    let full = s.to_toml_string();
    for line in full.lines() {
        let Some((key, _)) = line.split_once(" = ") else {
            continue;
        };
        let key = key.trim();
        let pos = text
            .lines()
            .position(|l| l.trim_start().starts_with(&format!("{key} =")))
            .unwrap_or_else(|| panic!("example.toml lacks key {key}"));
        let prev = text.lines().nth(pos.saturating_sub(1)).unwrap_or("");
        let own = text.lines().nth(pos).unwrap();
        assert!(
            prev.trim_start().starts_with('#') || own.contains('#'),
            "key {key} in example.toml has no comment"
        );
    }
}

#[test]
fn paper_scene_maps_onto_the_stage_defaults_and_effects_switch_flags() {
    let s = Scene::paper_test(1).unwrap();
    // The scene defaults are the the defaults of docs/model.md that the stages use.
    assert_eq!(s.sim_config(), tribo::dynamics::SimConfig::default());
    assert_eq!(
        s.topography_config(),
        tribo::topography::TopographyConfig::default()
    );
    let mut bare = s.clone();
    bare.effects = EffectSet::none();
    let e = bare.sim_config().effects;
    assert!(
        !e.rolling
            && !e.chamfers
            && !e.load_unload_weighting
            && !e.inlet_restraint
            && !e.reentry_redraw
            && !e.initial_overlap_redraw
            && !e.particle_histories
    );
    // Topography needs the tracks: histories are recorded for it.
    bare.effects.insert(Effect::Topography);
    assert!(bare.sim_config().effects.particle_histories);
}

#[test]
fn interpolation_key_and_defaults() {
    let base = "effects = []\n";
    let s = Scene::parse(base, "t", "t").unwrap();
    assert_eq!(s.interpolation_mode(), InterpolationMode::ExactHeight);
    let s = Scene::parse(
        &format!("{base}[particle]\nkind = \"sphere\"\nradius_m = 1e-3\n"),
        "t",
        "t",
    )
    .unwrap();
    assert_eq!(s.interpolation_mode(), InterpolationMode::Paper);
    let s = Scene::parse(
        &format!("{base}[curves]\ninterpolation = \"paper\"\n"),
        "t",
        "t",
    )
    .unwrap();
    assert_eq!(s.interpolation_mode(), InterpolationMode::Paper);
    // Written out and read back.
    let back = Scene::parse(&s.to_toml_string(), "t", "t").unwrap();
    assert_eq!(back.interpolation_mode(), InterpolationMode::Paper);
    let e = Scene::parse(
        &format!("{base}[curves]\ninterpolation = \"exact\"\n"),
        "scene.toml",
        "t",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("scene.toml:3:") && e.contains("exact_height"),
        "{e}"
    );
}

#[test]
fn method_key_defaults_reads_back_and_names_a_bad_value() {
    use tribo::dynamics::Method;
    let base = "effects = []\n";
    let s = Scene::parse(base, "t", "t").unwrap();
    assert_eq!(s.integrator.method, Method::Ros2);
    assert_eq!(s.sim_config().method, Method::Ros2);
    // The default is not written (records of ROS2 scenes stay as they were).
    assert!(!s.to_toml_string().contains("method"));
    let s = Scene::parse(
        &format!("{base}[integrator]\nmethod = \"ros34pw2\"\n"),
        "t",
        "t",
    )
    .unwrap();
    assert_eq!(s.sim_config().method, Method::Ros34pw2);
    let text = s.to_toml_string();
    assert!(text.contains("method = \"ros34pw2\""), "{text}");
    let back = Scene::parse(&text, "t", "t").unwrap();
    assert_eq!(back.integrator.method, Method::Ros34pw2);
    assert_eq!(s.to_json()["integrator"]["method"], "ros34pw2");
    let e = Scene::parse(
        &format!("{base}[integrator]\nmethod = \"rk4\"\n"),
        "scene.toml",
        "t",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("scene.toml:3:") && e.contains("rk4") && e.contains("ros34pw2"),
        "{e}"
    );
}

#[test]
fn event_steps_key_defaults_reads_back_and_names_a_bad_value() {
    use tribo::dynamics::EventSteps;
    let base = "effects = []\n";
    let s = Scene::parse(base, "t", "t").unwrap();
    assert_eq!(s.integrator.event_steps, EventSteps::InStep);
    assert_eq!(s.sim_config().event_steps, EventSteps::InStep);
    let s = Scene::parse(
        &format!("{base}[integrator]\nevent_steps = \"exact\"\n"),
        "t",
        "t",
    )
    .unwrap();
    assert_eq!(s.integrator.event_steps, EventSteps::Exact);
    assert_eq!(s.sim_config().event_steps, EventSteps::Exact);
    // Written out (and into the scene's JSON record) and read back.
    let text = s.to_toml_string();
    assert!(text.contains("event_steps = \"exact\""), "{text}");
    let back = Scene::parse(&text, "t", "t").unwrap();
    assert_eq!(back.integrator.event_steps, EventSteps::Exact);
    assert_eq!(s.to_json()["integrator"]["event_steps"], "exact");
    let e = Scene::parse(
        &format!("{base}[integrator]\nevent_steps = \"inside\"\n"),
        "scene.toml",
        "t",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("scene.toml:3:")
            && e.contains("inside")
            && e.contains("in_step")
            && e.contains("exact"),
        "{e}"
    );
}
