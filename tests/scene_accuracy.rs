//! The accuracy knobs converge: denser support orientations interpolate
//! better, tighter rtol follows the reference trajectory more closely, finer
//! topography grids approach the finest.

use tribo::curves::eval::CurveTable;
use tribo::report::accuracy::{orientation_rows, rtol_trajectory_rows, write_accuracy};
use tribo::scene::{resolve, Effect, EffectSet, MaterialsSpec, Scene};

#[test]
fn more_support_orientations_interpolate_better() {
    let p = tribo::particle::Particle::builtin_example();
    let rows = orientation_rows(
        &p,
        &MaterialsSpec::default(),
        &EffectSet::paper(),
        &[0, 40],
        120,
        3,
        None,
    )
    .unwrap();
    let (e0, e40) = (rows[0].error.unwrap(), rows[1].error.unwrap());
    assert!(e40 < 0.7 * e0, "+40 pairs {e40} vs critical only {e0}");
    assert!(rows[0].note.contains("ANALYTIC"));
}

#[test]
fn trajectory_error_falls_with_rtol() {
    let mut s = Scene::paper_test(2).unwrap();
    s.curves.library = Some("analytic".into());
    s.operating.n_particles = 6;
    s.operating.travel_m = 0.004;
    s.effects.remove(Effect::Topography);
    let (particle, _) = resolve::particle(&s).unwrap();
    let lib = resolve::analytic_library(&s, &particle).unwrap();
    let table = CurveTable::new(&lib.library, "analytic").unwrap();
    let runs: Vec<_> = [1e-3, 1e-4, 1e-5, 1e-7]
        .iter()
        .map(|&rtol| {
            let mut t = s.clone();
            t.integrator.rtol = rtol;
            let r = tribo::dynamics::simulate(&t.sim_config(), &table).unwrap();
            (
                rtol,
                r.timeseries.h0_m.clone(),
                r.wall_time_s,
                r.counters.steps_accepted,
            )
        })
        .collect();
    let rows = rtol_trajectory_rows(&runs, "short");
    let e: Vec<f64> = rows.iter().map(|r| r.error.unwrap()).collect();
    assert_eq!(e[3], 0.0, "the tightest is the reference");
    assert!(
        e[0] > 3.0 * e[1] && e[1] > 3.0 * e[2],
        "not converging: {e:?}"
    );
    let dir = tempfile::tempdir().unwrap();
    let table_md = write_accuracy(dir.path(), &rows, "test").unwrap();
    assert!(table_md.contains("0 (reference)"));
    for f in ["accuracy.md", "accuracy.json", "accuracy.png"] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
}
