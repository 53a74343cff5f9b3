//! Every figure is written as a PNG and an SVG of the same drawing, with the
//! content a reader needs: parameters in the title, axis titles with units,
//! legends, the F_N = 0 share, the paper's reference values; and the F_N
//! density in `summary.json` has no mass below 0.

use std::path::Path;
use tribo::report::doe::{write_report, DesignFactors, RunRecord, RunSamples};
use tribo::scene::pipeline::{run_scene, RunOptions};
use tribo::scene::{Effect, EffectSet, Scene};

/// Share of PNG pixels that are not white, and the number of distinct colours.
fn png_ink(path: &Path) -> (f64, usize) {
    let img = image::open(path).unwrap().to_rgb8();
    let n = (img.width() * img.height()) as f64;
    let mut colours = std::collections::HashSet::new();
    let mut ink = 0usize;
    for p in img.pixels() {
        if p.0 != [255, 255, 255] {
            ink += 1;
        }
        colours.insert(p.0);
    }
    (ink as f64 / n, colours.len())
}

fn svg(path: &Path) -> String {
    let s = std::fs::read_to_string(path.with_extension("svg"))
        .unwrap_or_else(|e| panic!("{}: {e}", path.with_extension("svg").display()));
    assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
    s
}

fn assert_contains(svg: &str, texts: &[&str], what: &str) {
    for t in texts {
        // SVG text is XML-escaped.
        let escaped = t
            .replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        assert!(svg.contains(&escaped), "{what}: SVG lacks {t:?}");
    }
}

#[test]
fn run_figures_are_png_and_svg_with_parameters_legends_and_units() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Scene::paper_test(2).unwrap();
    s.name = "short".into();
    s.curves.library = Some("analytic".into());
    s.operating.n_particles = 8;
    s.operating.travel_m = 0.02;
    s.topography.resolution_m = 40e-6;
    let mut fx = EffectSet::paper();
    fx.remove(Effect::ParticleHistories);
    s.effects = fx;
    let opts = RunOptions {
        root: dir.path().to_owned(),
        ..RunOptions::default()
    };
    let r = run_scene(&s, dir.path(), &opts).unwrap();
    let ts = dir.path().join("timeseries.png");
    let (ink, colours) = png_ink(&ts);
    assert!(
        ink > 0.03 && colours > 20,
        "timeseries.png: ink {ink}, {colours} colours"
    );
    let t = svg(&ts);
    assert_contains(
        &t,
        &[
            "n_p = 8, v_T = 0.12 m/s, F_g = 300 N, travel s = 0.02 m, seed 1",
            "F_N / N",
            "q·F_load / N",
            "F_k = q·F_load",
            "loaded particles",
            "h0 / mm",
            "dh0/dt / (mm/s)",
            "t / s",
            "dead weight F_g = 300 N",
            "mean F_N",
            "particle ",
        ],
        "timeseries",
    );
    // The count axis has integer ticks only.
    assert!(!t.contains(">0.5<") || !t.contains(">1.5<"));
    let d = dir.path().join("depth.png");
    assert!(png_ink(&d).0 > 0.02);
    assert_contains(
        &svg(&d),
        &["short: imprint depth", "x / mm", "depth / µm"],
        "depth",
    );
    // summary.json: F_N density on [0, ∞) plus the share at 0.
    let sum: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    let f = &sum["fn_n"];
    let x: Vec<f64> = serde_json::from_value(f["kde_x"].clone()).unwrap();
    let dens: Vec<f64> = serde_json::from_value(f["kde_density"].clone()).unwrap();
    let p0 = f["zero_fraction"].as_f64().unwrap();
    assert_eq!(x[0], 0.0);
    assert!(x.iter().all(|&v| v >= 0.0) && dens.iter().all(|&v| v >= 0.0));
    let dx = x[1] - x[0];
    let mass: f64 = dens.windows(2).map(|w| 0.5 * (w[0] + w[1]) * dx).sum();
    assert!((mass + p0 - 1.0).abs() < 0.02, "mass {mass} + p0 {p0}");
    let ts_fn = &r.sim.timeseries.fn_n[r.sim.stats_start_index..];
    let zeros = ts_fn.iter().filter(|&&v| v <= 0.0).count() as f64 / ts_fn.len() as f64;
    assert!(
        (p0 - zeros).abs() < 1e-12 && p0 > 0.0 && p0 < 1.0,
        "p0 {p0} vs {zeros}"
    );
    // The unweighted maximum is named as such.
    assert!(
        sum["counters"]["max_particle_f_load_unweighted_n"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert!(sum["counters"].get("max_particle_force_n").is_none());
}

/// A run record with the factors of paper test `k` (or other factors).
fn record(
    scene: &str,
    (n, v, f): (usize, f64, f64),
    seed: u64,
    depth_um: f64,
    area: f64,
) -> RunRecord {
    let factors = DesignFactors {
        n_particles: n,
        v_t_m_per_s: v,
        f_g_n: f,
    };
    RunRecord {
        max_depth_m: Some(depth_um * 1e-6),
        processed_fraction: Some(area),
        ..RunRecord::placeholder(scene, factors, seed)
    }
}

/// F_N samples: `zero_share` of them exactly 0, the rest spread over
/// 100…700 N, plus one outlier of 5000 N.
fn samples(zero_share: f64, n: usize) -> RunSamples {
    let zeros = (zero_share * n as f64).round() as usize;
    let mut fn_n: Vec<f64> = (0..n)
        .map(|i| {
            if i < zeros {
                0.0
            } else {
                100.0 + 600.0 * ((i * 7919) % n) as f64 / n as f64
            }
        })
        .collect();
    fn_n[n - 1] = 5000.0;
    RunSamples {
        h0_m: (0..n).map(|i| 4e-3 + 1e-4 * ((i % 17) as f64)).collect(),
        h0dot_m_per_s: (0..n).map(|i| 1e-3 * ((i % 13) as f64 - 6.0)).collect(),
        fn_n,
    }
}

#[test]
fn doe_figures_mark_the_zero_share_the_robust_range_and_table_3() {
    let dir = tempfile::tempdir().unwrap();
    let mut runs = Vec::new();
    let mut smp = Vec::new();
    for (k, &factors) in tribo::scene::PAPER_TESTS.iter().enumerate() {
        for seed in [1, 2] {
            runs.push(record(
                &format!("paper-test-{:02}", k + 1),
                factors,
                seed,
                150.0 + 10.0 * k as f64 + seed as f64,
                0.1 + 0.01 * seed as f64,
            ));
            smp.push(samples(0.25, 2000));
        }
    }
    let files = write_report(dir.path(), "figure test", &runs, &smp, &[]).unwrap();
    assert_eq!(files.pngs.len(), 4);
    assert_eq!(files.svgs.len(), 4);
    for (png, svg_path) in files.pngs.iter().zip(&files.svgs) {
        assert_eq!(&png.with_extension("svg"), svg_path);
        let (ink, colours) = png_ink(png);
        assert!(ink > 0.03 && colours > 10, "{}: ink {ink}", png.display());
    }
    let np = svg(&dir.path().join("factor-n_p.png"));
    assert_contains(
        &np,
        &[
            "v_T = 0.12 m/s, F_g = 300 N",
            "n_p   (tests 2, 3, 1, 4, 5)",
            "F_N / N",
            "h0 / mm",
            "25 %",
            "share of time with F_N = 0",
            "median",
            "mean",
            "whiskers: 5th–95th percentile",
            "max 5000",
        ],
        "factor n_p",
    );
    let vt = svg(&dir.path().join("factor-v_t.png"));
    assert_contains(
        &vt,
        &[
            "v_T / (m/s)   (tests 6, 7, 2, 8, 9)",
            "n_p = 10, F_g = 300 N",
        ],
        "factor v_T",
    );
    let topo = svg(&dir.path().join("topography-per-test.png"));
    assert_contains(
        &topo,
        &[
            "n_p   (tests 2, 3, 1, 4, 5)",
            "F_g / N   (tests 10, 11, 2, 12, 13)",
            "max depth / µm",
            "A_pro / A_tot / %",
            "error bar: 95 % Student-t confidence interval of that mean",
            "bar: mean over 2 seeds",
            "tests 1, 2 and 6 = 15.3, 19.8, 20.1 %",
        ],
        "topography per test",
    );
    // Table 3 marks: test 1 (n_p group), test 2 (all three groups), test 6 (v_T group).
    let diamonds = topo.matches("fill=\"#C80000\"").count();
    assert_eq!(diamonds, 5 + 1, "5 marks + the legend's");
}

#[test]
fn doe_without_paper_tests_says_table_3_is_not_shown() {
    let dir = tempfile::tempdir().unwrap();
    let runs = vec![
        record("a", (5, 0.1, 50.0), 1, 100.0, 0.05),
        record("b", (7, 0.1, 50.0), 1, 110.0, 0.06),
    ];
    let smp = vec![samples(0.1, 500), samples(0.0, 500)];
    write_report(dir.path(), "custom", &runs, &smp, &[]).unwrap();
    let topo = svg(&dir.path().join("topography-per-test.png"));
    assert_contains(&topo, &["none of which is in this design"], "custom design");
    assert_eq!(topo.matches("fill=\"#C80000\"").count(), 1, "legend only");
    let np = svg(&dir.path().join("factor-n_p.png"));
    // No zero share drawn where F_N never vanishes; 10 % where it does.
    assert_contains(&np, &["10 %"], "custom n_p");
}

#[test]
fn accuracy_figure_of_the_shipped_table_is_png_and_svg() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("results/accuracy/accuracy.json")).unwrap(),
    )
    .unwrap();
    let rows: Vec<tribo::report::accuracy::KnobRow> =
        serde_json::from_value(v["rows"].clone()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    tribo::report::accuracy::write_accuracy(dir.path(), &rows, "test").unwrap();
    let png = dir.path().join("accuracy.png");
    assert!(png_ink(&png).0 > 0.01);
    let s = svg(&png);
    assert_contains(
        &s,
        &["wall time / s", "relative error vs the finest setting"],
        "accuracy",
    );
    for r in rows
        .iter()
        .filter(|r| r.error.is_some_and(|e| e > 0.0) && r.wall_time_s.is_some())
    {
        assert_contains(&s, &[r.knob.as_str()], "accuracy legend");
    }
}
