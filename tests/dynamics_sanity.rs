//! Physical sanity flags of a run (`summary.json` → `sanity`) and
//! `--strict`: a specimen that never touches a particle, a run that spends
//! more than the allowed share of its loaded force evaluations beyond the
//! library, a footprint partly outside the particle sector; a normal run
//! raises none. Analytic ellipsoid library (labelled "analytic", never FE
//! results).

use std::path::Path;
use std::process::Command;
use tribo::curves::{analytic, eval::CurveTable};
use tribo::dynamics::output::{sanity, uncovered_footprint_fraction, SanityKind};
use tribo::dynamics::{simulate, SimConfig};

fn table() -> CurveTable {
    let lib =
        analytic::ellipsoid_library(1.06e-3, 1.6e-3, 2.45e-3, &analytic::default_force_grid_n())
            .unwrap();
    CurveTable::new(&lib, "analytic").unwrap()
}

fn kinds(cfg: &SimConfig) -> (Vec<SanityKind>, tribo::dynamics::output::Sanity) {
    let r = simulate(cfg, &table()).unwrap();
    let s = sanity(&r);
    (s.flags.iter().map(|f| f.kind).collect(), s)
}

#[test]
fn a_normal_run_raises_no_flag() {
    let cfg = SimConfig {
        n_particles: 10,
        travel_m: 0.05,
        ..Default::default()
    };
    let (k, s) = kinds(&cfg);
    assert!(k.is_empty(), "{s:?}");
    assert!(s.first_contact_t_s.is_some());
    assert!(s.loaded_force_evaluations > 0);
    assert!(s.uncovered_footprint_fraction < 1e-3, "{s:?}");
    assert!(s.time_without_contact_fraction < 0.5, "{s:?}");
}

#[test]
fn a_specimen_falling_freely_is_flagged_no_contact() {
    // 50 mm above the disc, 0.083 s of run: free fall covers 34 mm.
    let cfg = SimConfig {
        n_particles: 10,
        h0_initial_m: 0.05,
        travel_m: 0.01,
        ..Default::default()
    };
    let (k, s) = kinds(&cfg);
    assert_eq!(k, [SanityKind::NoContact], "{s:?}");
    assert_eq!(s.loaded_force_evaluations, 0);
    assert_eq!(s.time_without_contact_fraction, 1.0);
    assert!((s.time_without_contact_s - cfg.duration_s()).abs() < 2.0 * cfg.output_dt_s);
    assert!(
        s.flags[0].message.contains("h0_initial_m"),
        "{}",
        s.flags[0].message
    );
}

#[test]
fn a_load_beyond_the_library_is_flagged_and_the_threshold_is_the_scene_key() {
    // A library that ends at 20 N under F_g = 300 N on 10 particles: most
    // loaded evaluations lie beyond its last point.
    let grid: Vec<f64> = analytic::default_force_grid_n()
        .into_iter()
        .filter(|&f| f <= 20.0)
        .collect();
    let lib = analytic::ellipsoid_library(1.06e-3, 1.6e-3, 2.45e-3, &grid).unwrap();
    let short = CurveTable::new(&lib, "analytic").unwrap();
    let cfg = SimConfig {
        n_particles: 10,
        travel_m: 0.05,
        ..Default::default()
    };
    let r = simulate(&cfg, &short).unwrap();
    let s = sanity(&r);
    let k: Vec<_> = s.flags.iter().map(|f| f.kind).collect();
    assert_eq!(k, [SanityKind::Extrapolation], "{s:?}");
    assert!(s.extrapolated_fraction > 0.1, "{s:?}");
    assert!(s.max_particle_f_load_n > 20.0, "{s:?}");
    let m = &s.flags[0].message;
    assert!(m.contains("max_extrapolated_fraction = 1 %"), "{m}");
    // The same run with the threshold above its fraction raises nothing,
    // and the full library (to 5 kN) does not extrapolate at all.
    let mut lax = cfg.clone();
    lax.sanity.max_extrapolated_fraction = 1.0;
    assert!(sanity(&simulate(&lax, &short).unwrap()).flags.is_empty());
    let full = sanity(&simulate(&cfg, &table()).unwrap());
    assert_eq!(full.extrapolated_evaluations, 0, "{full:?}");
    // The threshold is range-checked with its key.
    lax.sanity.max_extrapolated_fraction = 1.5;
    let e = simulate(&lax, &table()).unwrap_err().to_string();
    assert!(
        e.contains("sanity.max_extrapolated_fraction") && e.contains("[0, 1]"),
        "{e}"
    );
}

#[test]
fn a_footprint_partly_outside_the_sector_is_flagged_with_its_share() {
    // The sector ends at ρ = 105 mm; the footprint spans x ∈ [85, 115] mm
    // from the disc axis: about a third of it is never passed.
    let cfg = SimConfig {
        n_particles: 10,
        travel_m: 0.02,
        sector_r_max_m: 0.105,
        ..Default::default()
    };
    let u = uncovered_footprint_fraction(&cfg);
    assert!(u > 0.30 && u < 0.36, "uncovered share {u}");
    let (k, s) = kinds(&cfg);
    assert_eq!(k, [SanityKind::FootprintOutsideSector], "{s:?}");
    assert_eq!(s.uncovered_footprint_fraction, u);
    // The default sector covers the footprint (corner slivers only).
    assert!(uncovered_footprint_fraction(&SimConfig::default()) < 1e-4);
}

fn tribo(args: &[&str], cwd: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tribo"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

#[test]
fn strict_turns_flags_into_a_nonzero_exit_on_simulate_run_and_doe() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("fall.json"),
        r#"{"h0_initial_m": 0.05, "n_particles": 10}"#,
    )
    .unwrap();
    let base = [
        "simulate",
        "--analytic-library",
        "ellipsoid",
        "--travel",
        "0.01",
        "--config",
        "fall.json",
        "--disable",
        "particle_histories",
    ];
    let mut lax: Vec<&str> = base.to_vec();
    lax.extend(["--out", "lax"]);
    let o = tribo(&lax, d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("warning: simulate: no particle touched"),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("lax/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["sanity"]["flags"][0]["kind"], "no_contact");
    assert_eq!(summary["sanity"]["time_without_contact_fraction"], 1.0);

    let mut strict: Vec<&str> = base.to_vec();
    strict.extend(["--out", "strict", "--strict"]);
    let o = tribo(&strict, d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("--strict: simulate raised 1 sanity flag"),
        "{err}"
    );
    assert!(err.contains("- no particle touched the specimen"), "{err}");

    // A scene whose sector leaves a third of the footprint bare.
    std::fs::write(
        d.join("narrow.toml"),
        "name = \"narrow\"\neffects = [\"plasticity\", \"hardening\", \"load_unload\", \"rolling\", \
         \"chamfers\", \"inlet_restraint\", \"reentry_redraw\", \"initial_redraw\"]\n\
         [curves]\nlibrary = \"analytic\"\n[operating]\nn_particles = 6\ntravel_m = 0.01\n\
         [tribometer]\nsector_r_max_m = 0.105\n",
    )
    .unwrap();
    let o = tribo(&["run", "narrow.toml", "--out", "run-lax"], d);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = tribo(
        &["run", "narrow.toml", "--out", "run-strict", "--strict"],
        d,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("scene narrow raised 1 sanity flag"), "{err}");
    assert!(err.contains("outside the particle sector"), "{err}");
    let scene_summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("run-strict/scene-summary.json")).unwrap())
            .unwrap();
    assert_eq!(
        scene_summary["dynamics"]["sanity"]["flags"][0]["kind"],
        "footprint_outside_sector"
    );
    let o = tribo(
        &[
            "doe",
            "narrow.toml",
            "--repeats",
            "2",
            "--jobs",
            "1",
            "--out",
            "doe",
            "--strict",
        ],
        d,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("design raised 2 sanity flag"), "{err}");
    assert!(
        err.contains("narrow seed 1:") && err.contains("narrow seed 2:"),
        "{err}"
    );
    let report = std::fs::read_to_string(d.join("doe/report.md")).unwrap();
    assert!(
        report.contains("## Runs with sanity flags") && report.contains("- narrow seed 2:"),
        "{report}"
    );

    // A scene sets the threshold; an out-of-range value names the key.
    std::fs::write(
        d.join("bad.toml"),
        "effects = []\n[curves]\nlibrary = \"analytic\"\n[sanity]\nmax_extrapolated_fraction = 2\n",
    )
    .unwrap();
    let o = tribo(&["run", "bad.toml", "--out", "bad"], d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("sanity.max_extrapolated_fraction") && err.contains("bad.toml:5"),
        "{err}"
    );
}
