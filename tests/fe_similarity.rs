//! Grain size by similarity, proved with the FE stage (docs/model.md §5.2):
//! the built-in example particle at scale 1 and at scale s = 0.5 (every
//! vertex × 0.5), one support orientation, copper and steel, dolfinx at the
//! draft level, small strain, each planned by `fe::prepare` with the force
//! target scaled by s² (5 kN and 1.25 kN), so that the sizing rules give a
//! geometrically similar problem. If the decks hide no length or force
//! scale (penalty, tolerances, strain clamp, mesh floors), the scale-0.5
//! depths are Δz_s(F) = s·Δz₁(F/s²), and the Eq. 1 curve of the scale-1
//! pair seen through `CurveTable::scaled(0.5)` is the scale-0.5 grain's.
//! Four draft jobs, about 1–2 CPU-min: ignored by default; run with
//! `cargo test --release --test fe_similarity -- --ignored --nocapture`.

use nalgebra::{Point3, Vector3};
use std::path::{Path, PathBuf};
use std::process::Command;
use tribo::curves::{OrientationCurve, Provenance};
use tribo::fe::levels::AccuracyLevel;
use tribo::fe::manifest::{Body, Manifest};
use tribo::fe::post::{gap_height_eq1, DepthCurve};
use tribo::fe::prepare::{prepare, PrepareOptions};
use tribo::particle::Particle;

const SCALE: f64 = 0.5;
/// Largest relative difference allowed between Δz_s(F) and s·Δz₁(F/s²):
/// far inside the draft level's own discretisation error (+2…+6 % force
/// against the fine level, docs/accuracy.md).
const TOL_REL: f64 = 1e-2;

fn tribo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tribo"))
}

/// Prepares `particle` (draft, dolfinx, force target `f_target_n`) under
/// `out`, keeps only the Eq. 1 job pair of the orientation nearest to `r`
/// (or orientation 0), runs it, and returns (r, h_p, copper curve, steel
/// curve).
fn run_pair(
    particle: &Particle,
    out: &Path,
    f_target_n: f64,
    r: Option<Vector3<f64>>,
) -> (Vector3<f64>, f64, DepthCurve, DepthCurve) {
    let backend = tribo::fe::run::backend_by_name("dolfinx").unwrap();
    let mut opts = PrepareOptions::new(AccuracyLevel::Draft);
    opts.out_dir = out.to_path_buf();
    opts.force_target_n = f_target_n;
    let summary = prepare(particle, backend.as_ref(), &opts).unwrap();
    let mpath: PathBuf = summary.manifest_path.clone();
    let mut m: Manifest = summary.manifest;
    let i = match r {
        None => 0,
        Some(r) => (0..m.orientations.len())
            .max_by(|&a, &b| {
                let da = Vector3::from(m.orientations[a].r_body).dot(&r);
                let db = Vector3::from(m.orientations[b].r_body).dot(&r);
                da.total_cmp(&db)
            })
            .unwrap(),
    };
    let o = m.orientations[i].clone();
    let r_i = Vector3::from(o.r_body);
    let copper = m.job(i, Body::Copper).unwrap().clone();
    // Eq. 1 pairs the copper job of r with the steel job of −r.
    let steel = m.job(o.antipode, Body::Steel).unwrap().clone();
    m.jobs.retain(|j| j.id == copper.id || j.id == steel.id);
    m.save(&mpath).unwrap();
    let results = out.join("results");
    let o_run = tribo()
        .args([
            "fe-run",
            "--jobs",
            "2",
            "--no-post",
            "--no-progress",
            "--manifest",
        ])
        .arg(&mpath)
        .arg("--results")
        .arg(&results)
        .output()
        .unwrap();
    assert!(
        o_run.status.success(),
        "fe-run failed:\n{}{}",
        String::from_utf8_lossy(&o_run.stderr),
        String::from_utf8_lossy(&o_run.stdout)
    );
    let curve = |hash: &str| {
        let c = tribo::fe::run::load_cached(&results, hash).expect("cached result");
        println!(
            "  job {}: {} steps, stop {}, solver wall {:.1} s",
            c.job_id,
            c.steps.len(),
            c.stop_reason,
            c.solver_wall_s
        );
        DepthCurve::from_steps(&c.steps).expect("a valid curve")
    };
    (r_i, o.h_p_m, curve(&copper.hash), curve(&steel.hash))
}

/// The Eq. 1 curve of one job pair (depths at the grid forces) given to
/// every direction of an isotropic library, as a table.
fn isotropic_table(
    p: &Particle,
    r: &Vector3<f64>,
    h_p_m: f64,
    grid: &[f64],
    cu: &DepthCurve,
    st: &DepthCurve,
) -> tribo::curves::eval::CurveTable {
    let dz1: Vec<f64> = grid.iter().map(|&f| cu.depth_at(f).0).collect();
    let dz2: Vec<f64> = grid.iter().map(|&f| st.depth_at(f).0).collect();
    let curve = OrientationCurve {
        r_body: [r.x, r.y, r.z],
        kind: "extra".into(),
        h_p_m,
        h_m: dz1
            .iter()
            .zip(&dz2)
            .map(|(&a, &b)| gap_height_eq1(h_p_m, a, b))
            .collect(),
        dz1_m: dz1,
        dz2_m: dz2,
    };
    let prov = Provenance {
        source: "fe".into(),
        description: "one dolfinx draft job pair, given to every direction".into(),
        particle_hash: p.hash.clone(),
        solver: "dolfinx".into(),
        accuracy: "draft".into(),
        tribo_version: env!("CARGO_PKG_VERSION").into(),
        wall_time_s: 0.0,
        details: serde_json::Value::Null,
    };
    let lib = tribo::scene::sphere_fe::isotropic_library(0.5 * h_p_m, grid, &curve, prov).unwrap();
    tribo::curves::eval::CurveTable::new(&lib, &p.name).unwrap()
}

#[test]
#[ignore = "four dolfinx draft jobs, ~1–2 CPU-min; run with --ignored"]
fn example_at_half_scale_is_the_scaled_scale_one_curve() {
    // A fixed folder under the target dir: the FE cache (by content hash,
    // verified by fe-run) makes a rerun cheap; delete it to rerun the solver.
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fe_similarity");
    let p1 = Particle::builtin_example();
    let v: Vec<Point3<f64>> = p1
        .vertices_body_m
        .iter()
        .map(|v| Point3::from(v.coords * SCALE))
        .collect();
    let (ps, _) = Particle::from_indexed(
        "example-half",
        Path::new("example-half"),
        v,
        p1.triangles.clone(),
    )
    .unwrap();
    println!("scale 1 (5 kN target):");
    let (r1, hp1, cu1, st1) = run_pair(&p1, &tmp.join("s1"), 5000.0, None);
    println!("scale {SCALE} ({} N target):", 5000.0 * SCALE * SCALE);
    let (rs, hps, cus, sts) = run_pair(&ps, &tmp.join("s05"), 5000.0 * SCALE * SCALE, Some(r1));
    assert!(
        r1.dot(&rs) > 1.0 - 1e-9,
        "support orientations differ: {r1:?} vs {rs:?}"
    );
    assert!((hps - SCALE * hp1).abs() < 1e-9 * hp1, "h_p {hps} vs {hp1}");

    // 1. Depth curves per material: Δz_s(F) = s·Δz₁(F/s²).
    for (what, c1, cs) in [("copper", &cu1, &cus), ("steel", &st1, &sts)] {
        let top = cs.max_force_n().min(c1.max_force_n() * SCALE * SCALE);
        let mut worst: f64 = 0.0;
        let mut n = 0;
        for &f in cs.force_n.iter().filter(|&&f| f >= top / 100.0 && f <= top) {
            let ds = cs.depth_at(f).0;
            let d1 = c1.depth_at(f / (SCALE * SCALE)).0;
            worst = worst.max((ds - SCALE * d1).abs() / ds);
            n += 1;
        }
        println!("{what}: max |Δz_s(F) − s·Δz₁(F/s²)| / Δz_s = {worst:.2e} over {n} forces up to {top:.0} N");
        assert!(n >= 10, "{what}: only {n} compared forces");
        assert!(
            worst < TOL_REL,
            "{what}: similarity broken by {worst:.3e} (> {TOL_REL})"
        );
    }

    // 2. The Eq. 1 library of the scale-1 pair seen through
    // CurveTable::scaled(s) against the library of the scale-s pair on the
    // force grid × s² (both built as fe::post builds a library: depths at
    // the grid forces, linear in F between them).
    let f_top1 = cu1.max_force_n().min(st1.max_force_n());
    let grid1: Vec<f64> = std::iter::once(0.0)
        .chain((0..48).map(|k| {
            let (a, b) = (1.0f64.ln(), f_top1.ln());
            (a + (b - a) * k as f64 / 47.0).exp()
        }))
        .collect();
    let grid_s: Vec<f64> = grid1.iter().map(|f| f * SCALE * SCALE).collect();
    let t1 = isotropic_table(&p1, &r1, hp1, &grid1, &cu1, &st1);
    let ts = isotropic_table(&ps, &rs, hps, &grid_s, &cus, &sts);
    let view = t1.scaled(SCALE);
    let (mut h1, mut h2) = (0, 0);
    let c = view.curve_at(&r1, &mut h1);
    let d = ts.curve_at(&rs, &mut h2);
    assert!((c.h0_m() - d.h0_m()).abs() < 1e-12 * hps);
    let top = *grid_s.last().unwrap();
    let (mut worst_h, mut worst_f, mut n) = (0.0f64, 0.0f64, 0);
    let mut seg = 0;
    for k in 0..400 {
        let f = top * (1e-3f64).powf(1.0 - k as f64 / 399.0);
        let (h_scaled, extra) = c.h_star_m(f);
        let (h_direct, _) = d.h_star_m(f);
        assert!(!extra);
        worst_h = worst_h.max((h_scaled - h_direct).abs() / (hps - h_direct));
        let f_back = c.force_load_n(h_direct, &mut seg).force_n;
        worst_f = worst_f.max((f_back - f).abs() / f);
        n += 1;
    }
    println!(
        "Eq. 1 library of the scale-1 pair via CurveTable::scaled({SCALE}) against the scale-{SCALE} pair's: \
         max |h*_s(F) − h_s(F)| / Δz_s = {worst_h:.2e}, max |F*_s(h_s(F)) − F| / F = {worst_f:.2e} \
         over {n} forces from {:.2} to {top:.0} N",
        top * 1e-3
    );
    assert!(worst_h < TOL_REL, "approach error {worst_h:.3e}");
    assert!(worst_f < 2.0 * TOL_REL, "force error {worst_f:.3e}");
}
