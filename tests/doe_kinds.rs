//! Per-kind numbers in the DOE report (docs/model.md §5.3): a design of
//! two-kind scenes carries each kind's count, mean size and share of F_N
//! in report.md, doe.json and doe.csv, equal to the runs' own summaries;
//! a one-kind design keeps the one-kind format (no per-kind keys,
//! columns or section).

use std::path::Path;
use tribo::scene::design::{run_design, DoeOptions};
use tribo::scene::pipeline::RunOptions;
use tribo::scene::{Effect, KindSpec, ParticleKind, Scene};

fn tiny(k: usize, mixture: bool) -> Scene {
    let mut s = Scene::paper_test(k).unwrap();
    s.curves.library = Some("analytic".into());
    s.operating.n_particles = 8;
    s.operating.travel_m = 0.008;
    s.effects.remove(Effect::Plots);
    s.effects.remove(Effect::Topography);
    if mixture {
        s.particles = vec![
            KindSpec {
                name: Some("rock".into()),
                kind: ParticleKind::Example,
                fraction: 0.75,
                ..Default::default()
            },
            KindSpec {
                name: Some("ball".into()),
                kind: ParticleKind::Sphere,
                radius_m: Some(1.5e-3),
                fraction: 0.25,
                ..Default::default()
            },
        ];
    }
    s
}

fn design(dir: &Path, mixture: bool) -> tribo::scene::design::DoeOutcome {
    let opts = DoeOptions {
        jobs: 2,
        repeats: 1,
        run: RunOptions {
            root: dir.to_owned(),
            depth_map_files: false,
            ..RunOptions::default()
        },
        title: "kinds".into(),
    };
    let out = run_design(
        &[tiny(2, mixture), tiny(11, mixture)],
        dir,
        &opts,
        &|_, _, _| {},
    )
    .unwrap();
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    out
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

const ONE_KIND_CSV_HEADER: &str = "scene,seed,n_particles,v_t_m_per_s,f_g_n,\
fn_mean_n,fn_std_n,fn_min_n,fn_q1_n,fn_median_n,fn_q3_n,fn_max_n,\
h0_mean_m,h0_std_m,h0_min_m,h0_max_m,\
h0dot_mean_m_per_s,h0dot_std_m_per_s,h0dot_min_m_per_s,h0dot_max_m_per_s,\
mean_fn_over_fg,momentum_relative_error,max_depth_m,processed_fraction,\
steps_accepted,extrapolated_evaluations,library,interpolation,run_dir";

#[test]
fn mixture_design_reports_per_kind() {
    let dir = tempfile::tempdir().unwrap();
    let out = design(dir.path(), true);
    assert_eq!(out.runs.len(), 2);
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(md.contains("## Per particle kind"), "{md}");
    let csv = std::fs::read_to_string(dir.path().join("doe.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    let doe = read_json(&dir.path().join("doe.json"));
    for (i, r) in out.runs.iter().enumerate() {
        assert_eq!(r.kinds.len(), 2, "{}", r.scene);
        // The run's own summary.
        let sum = read_json(&dir.path().join(&r.run_dir).join("summary.json"));
        let kinds = sum["kinds"].as_array().unwrap();
        let share: f64 = r.kinds.iter().map(|k| k.fn_share).sum();
        assert!((share - 1.0).abs() < 1e-12 || share == 0.0, "{share}");
        assert_eq!(
            r.kinds.iter().map(|k| k.n_particles).sum::<usize>(),
            r.factors.n_particles
        );
        let row = csv.lines().nth(i + 1).unwrap();
        // The library label is quoted and may hold commas: read the
        // per-kind columns (the last 8) from the end.
        let cells: Vec<&str> = row.rsplitn(9, ',').collect();
        let tail: Vec<&str> = cells[..8].iter().rev().copied().collect();
        for (j, (k, ks)) in r.kinds.iter().zip(kinds).enumerate() {
            assert_eq!(k.name, ks["name"].as_str().unwrap());
            assert_eq!(k.n_particles as u64, ks["n_particles"].as_u64().unwrap());
            assert_eq!(k.mean_fn_n, ks["mean_fn_n"].as_f64().unwrap());
            assert_eq!(k.fn_share, ks["fn_share"].as_f64().unwrap());
            assert_eq!(k.mean_size_m, ks["drawn_sizes"]["mean_m"].as_f64().unwrap());
            // doe.json carries the same records.
            assert_eq!(doe["runs"][i]["kinds"][j]["name"], ks["name"]);
            assert_eq!(doe["runs"][i]["kinds"][j]["fn_share"], ks["fn_share"]);
            // doe.csv: n, mean size, mean F_N, share per kind.
            assert_eq!(col(&format!("n_{}", k.name)), header.len() - 8 + 4 * j);
            assert_eq!(tail[4 * j].parse::<usize>().unwrap(), k.n_particles);
            assert_eq!(tail[4 * j + 2].parse::<f64>().unwrap(), k.mean_fn_n);
            assert_eq!(tail[4 * j + 3].parse::<f64>().unwrap(), k.fn_share);
            // report.md: one row per run and kind.
            let line = format!("| {} | {} | {} |", r.scene, r.seed, k.name);
            assert!(md.contains(&line), "{line}\n{md}");
        }
    }
}

#[test]
fn one_kind_design_keeps_the_one_kind_format() {
    let dir = tempfile::tempdir().unwrap();
    let out = design(dir.path(), false);
    assert!(out.runs.iter().all(|r| r.kinds.is_empty()));
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(!md.contains("Per particle kind"));
    let csv = std::fs::read_to_string(dir.path().join("doe.csv")).unwrap();
    assert_eq!(csv.lines().next().unwrap(), ONE_KIND_CSV_HEADER);
    let doe = read_json(&dir.path().join("doe.json"));
    for r in doe["runs"].as_array().unwrap() {
        assert!(r.get("kinds").is_none(), "{r}");
    }
}
