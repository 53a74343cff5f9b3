//! `run_design` on a tiny design (2 scenes × 2 seeds, short travel): the
//! report has the expected files, and its numbers agree with the runs'
//! own outputs.

use tribo::report::stats::{student_t_quantile, Summary};
use tribo::scene::design::{run_design, DoeOptions};
use tribo::scene::pipeline::RunOptions;
use tribo::scene::{Effect, Scene};

fn tiny(k: usize) -> Scene {
    let mut s = Scene::paper_test(k).unwrap();
    s.curves.library = Some("analytic".into());
    s.operating.n_particles = 5;
    s.operating.travel_m = 0.008;
    s.topography.resolution_m = 50e-6;
    s.effects.remove(Effect::Plots);
    s
}

#[test]
fn tiny_design_report_matches_the_runs() {
    let dir = tempfile::tempdir().unwrap();
    // Tests 2 and 11 differ only in F_g (300 N vs 200 N): one factor varied.
    let scenes = vec![tiny(2), tiny(11)];
    let opts = DoeOptions {
        jobs: 2,
        repeats: 2,
        run: RunOptions {
            root: dir.path().to_owned(),
            // `tribo doe`'s default: no depth-map data files per run.
            depth_map_files: false,
            ..RunOptions::default()
        },
        title: "tiny".into(),
    };
    let out = run_design(&scenes, dir.path(), &opts, &|_, _, _| {}).unwrap();
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    assert_eq!(out.runs.len(), 4);
    for f in [
        "report.md",
        "doe.json",
        "doe.csv",
        "factor-f_g.png",
        "topography-per-test.png",
    ] {
        let p = dir.path().join(f);
        assert!(
            p.exists() && std::fs::metadata(&p).unwrap().len() > 100,
            "{f}"
        );
    }
    // n_p and v_T are not varied: no plot, and the report says so.
    assert!(!dir.path().join("factor-n_p.png").exists());
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(md.contains("Not varied"), "{md}");
    assert!(md.contains("paper-test-02") && md.contains("paper-test-11"));
    // The invariant column agrees with the check of each record (short
    // runs include the initial fall, so mean F_N/F_g may miss 1).
    let flagged = md.matches("**SUSPECT**").count();
    let failing = out
        .runs
        .iter()
        .filter(|r| !tribo::report::doe::invariants_hold(r))
        .count();
    assert_eq!(flagged, failing, "{md}");
    assert!(out.runs.iter().all(|r| r.h0_m.min > 0.0));

    // Seeds: scene seed, seed + 1; each run has its own folder and outputs.
    let seeds: Vec<(String, u64)> = out.runs.iter().map(|r| (r.scene.clone(), r.seed)).collect();
    assert_eq!(
        seeds,
        [
            ("paper-test-02".into(), 1),
            ("paper-test-02".into(), 2),
            ("paper-test-11".into(), 1),
            ("paper-test-11".into(), 2)
        ]
    );
    for r in &out.runs {
        let run_dir = dir.path().join(&r.run_dir);
        // The record's mean F_N equals the mean of the run's own time series
        // over the statistics window.
        let dynamics: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run_dir.join("summary.json")).unwrap())
                .unwrap();
        let mean_fn = dynamics["fn_n"]["mean"].as_f64().unwrap();
        assert!(
            (mean_fn - r.fn_n.mean).abs() <= 1e-9 * mean_fn.abs().max(1.0),
            "{mean_fn} vs {}",
            r.fn_n.mean
        );
        assert!((r.mean_fn_over_fg - r.fn_n.mean / r.factors.f_g_n).abs() < 1e-12);
        let topo: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run_dir.join("topography.json")).unwrap(),
        )
        .unwrap();
        let d = topo["max_depth_m"].as_f64().unwrap();
        assert!((d - r.max_depth_m.unwrap()).abs() <= 1e-9 * d.max(1e-12));
        assert!(r.processed_fraction.is_some());
        // Small output: the summary figures stay, the depth-map data do not.
        for f in ["depth.npy", "depth.vti"] {
            assert!(!run_dir.join(f).exists(), "{}: {f}", r.run_dir);
        }
        let listed: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run_dir.join("scene-summary.json")).unwrap(),
        )
        .unwrap();
        let listed: Vec<&str> = listed["files"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|v| v.as_str())
            .collect();
        assert!(listed.contains(&"topography.json") && !listed.contains(&"depth.npy"));
        // The momentum balance of the continuous model holds to integration accuracy.
        assert!(
            r.momentum_relative_error < 1e-6,
            "{}",
            r.momentum_relative_error
        );
    }
    // Different seeds give different runs.
    assert_ne!(out.runs[0].fn_n.mean, out.runs[1].fn_n.mean);

    // doe.json: the per-test interval is the t-interval of the two seeds.
    let doe: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("doe.json")).unwrap())
            .unwrap();
    assert_eq!(doe["runs"].as_array().unwrap().len(), 4);
    let p0 = &doe["points"][0];
    assert_eq!(p0["scene"], "paper-test-02");
    let depths: Vec<f64> = out.runs[..2]
        .iter()
        .map(|r| r.max_depth_m.unwrap())
        .collect();
    let s = Summary::of(&depths).unwrap();
    let hw = student_t_quantile(0.975, 1.0) * s.std / 2f64.sqrt();
    let got = p0["max_depth_m"]["half_width"].as_f64().unwrap();
    assert!((got - hw).abs() <= 1e-9 * hw.max(1e-15), "{got} vs {hw}");
    assert!(
        (p0["max_depth_m"]["mean"].as_f64().unwrap() - s.mean).abs() <= 1e-12 * s.mean.max(1e-15)
    );

    // doe.csv: a header and one row per run.
    let csv = std::fs::read_to_string(dir.path().join("doe.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .contains("momentum_relative_error"));
}
