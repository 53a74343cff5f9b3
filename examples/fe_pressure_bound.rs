//! An analytic bound on every FE curve of a manifest: a perfectly plastic
//! body carries at most about 3σ_y (Tabor's constraint factor) over its real
//! contact area, and pile-up makes that area at most about 1.5× the rigid
//! contact set A_geo(d) = area{H ≤ d} of the job's height field, so
//! F(d) ≤ 4.5·σ_y·A_geo(d) (docs/validation/fe-route.md, "The contact
//! cover"). Prints F/(σ_y·A_geo) per job at the given depths (σ_y = σ0 for
//! copper, A of Johnson–Cook for steel, which hardens and may exceed the
//! bound), the median and 90th percentile per body and orientation kind.
//!
//! With `--against LIBRARY` the jobs of that library (by id, its provenance
//! names their cached results) are printed next to the manifest's, with
//! the approach Δz at 1 / 10 / 30 / 100 / 1 000 / 5 000 N of both, and the
//! solver CPU of both.
//!
//! ```sh
//! cargo run --release --example fe_pressure_bound -- \
//!     --manifest solver_decks/example/draft-dolfinx/manifest.json \
//!     [--results results] [--depths-um 5,10,20,40] \
//!     [--against results/example-particle/library.json]
//! ```

use clap::Parser;
use std::collections::BTreeMap;
use std::path::PathBuf;
use tribo::fe::job::{Material, StepRecord};
use tribo::fe::manifest::Manifest;
use tribo::fe::run::{load_cached, JOB_INPUT_FILE};

#[derive(Parser)]
struct Args {
    /// Manifest written by fe-prepare.
    #[arg(long)]
    manifest: PathBuf,
    /// Results folder holding `cache/` (default: the project's `results`).
    #[arg(long, default_value = "results")]
    results: PathBuf,
    /// Depths at which the ratio is taken, µm.
    #[arg(long, default_value = "5,10,20,40", value_delimiter = ',')]
    depths_um: Vec<f64>,
    /// A library whose jobs (same ids) are compared with the manifest's.
    #[arg(long)]
    against: Option<PathBuf>,
}

/// Force at depth d on the piecewise-linear curve from (0, 0); None beyond its end.
fn force_at(steps: &[StepRecord], d: f64) -> Option<f64> {
    let mut prev = (0.0, 0.0);
    for s in steps {
        if s.depth_m >= d {
            let t = (d - prev.0) / (s.depth_m - prev.0).max(1e-300);
            return Some(prev.1 + t * (s.force_n - prev.1));
        }
        prev = (s.depth_m, s.force_n);
    }
    None
}

/// Depth at force f (the first crossing), µm; None beyond the curve's end.
fn depth_at_um(steps: &[StepRecord], f: f64) -> Option<f64> {
    let mut prev = (0.0, 0.0);
    for s in steps {
        if s.force_n >= f {
            let t = (f - prev.1) / (s.force_n - prev.1).max(1e-300);
            return Some(1e6 * (prev.0 + t * (s.depth_m - prev.0)));
        }
        prev = (s.depth_m, s.force_n);
    }
    None
}

fn yield_pa(m: &Material) -> f64 {
    match *m {
        Material::PerfectPlastic { sigma0_pa, .. } => sigma0_pa,
        Material::JohnsonCook { a_pa, .. } => a_pa,
        Material::Elastic { e_pa, .. } => e_pa,
    }
}

fn fmt(v: Option<f64>, w: usize, p: usize) -> String {
    v.map_or_else(|| format!("{:>w$}", "-"), |x| format!("{x:>w$.p$}"))
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let m = Manifest::load(&a.manifest)?;
    let base = Manifest::base_dir(&a.manifest);
    let old: BTreeMap<String, String> = match &a.against {
        Some(p) => {
            let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p)?)?;
            v["provenance"]["details"]["jobs"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|j| Some((j["id"].as_str()?.into(), j["hash"].as_str()?.into())))
                .collect()
        }
        None => BTreeMap::new(),
    };
    let forces = [1.0, 10.0, 30.0, 100.0, 1000.0, 5000.0];
    print!("{:<8} {:<7}", "job", "kind");
    for d in &a.depths_um {
        print!(" {:>7}", format!("{d}um"));
    }
    if !old.is_empty() {
        print!("  | against:");
        for d in &a.depths_um {
            print!(" {:>7}", format!("{d}um"));
        }
        print!("  | dz new/against at 1/10/30/100/1k/5k N | CPU s new/against");
    }
    println!();
    let mut groups: BTreeMap<(String, &'static str), Vec<f64>> = BTreeMap::new();
    let mut groups_old: BTreeMap<(String, &'static str), Vec<f64>> = BTreeMap::new();
    let mut dz_ratio: BTreeMap<(String, &'static str), Vec<Vec<f64>>> = BTreeMap::new();
    let mut n_over = (0, 0);
    for j in &m.jobs {
        let Some(res) = load_cached(&a.results, &j.hash) else {
            continue;
        };
        let input: tribo::fe::backend::JobInput = serde_json::from_str(&std::fs::read_to_string(
            base.join(&j.dir).join(JOB_INPUT_FILE),
        )?)?;
        let hf = &input.height_field;
        let sy = yield_pa(&input.material);
        let perfect = matches!(input.material, Material::PerfectPlastic { .. });
        let kind = m.orientations[j.orientation].kind.clone();
        let body: &'static str = if perfect { "copper" } else { "steel" };
        let ratios = |steps: &[StepRecord]| -> Vec<Option<f64>> {
            a.depths_um
                .iter()
                .map(|&d_um| {
                    let d = d_um * 1e-6;
                    let n = hf.height_m.iter().filter(|&&h| h <= d).count();
                    let area = n as f64 * hf.dx_m * hf.dy_m;
                    force_at(steps, d).map(|f| f / (sy * area))
                })
                .collect()
        };
        let r = ratios(&res.steps);
        print!("{:<8} {:<7}", j.id, kind);
        for x in &r {
            print!(" {}", fmt(*x, 7, 2));
        }
        for x in r.iter().flatten() {
            groups.entry((kind.clone(), body)).or_default().push(*x);
            if perfect {
                n_over.1 += 1;
                if *x > 4.5 {
                    n_over.0 += 1;
                }
            }
        }
        if let Some(o) = old.get(&j.id).and_then(|h| load_cached(&a.results, h)) {
            let ro = ratios(&o.steps);
            print!("  |         ");
            for x in &ro {
                print!(" {}", fmt(*x, 7, 2));
            }
            for x in ro.iter().flatten() {
                groups_old.entry((kind.clone(), body)).or_default().push(*x);
            }
            print!("  |");
            let mut row = Vec::new();
            for &f in &forces {
                let q = depth_at_um(&res.steps, f)
                    .zip(depth_at_um(&o.steps, f))
                    .map(|(n, o)| n / o);
                print!(" {}", fmt(q, 5, 2));
                row.push(q.unwrap_or(f64::NAN));
            }
            print!(" | {:.0}/{:.0}", res.solver_cpu_s, o.solver_cpu_s);
            dz_ratio.entry((kind.clone(), body)).or_default().push(row);
        }
        println!();
    }
    println!("\nF/(sigma_y A_geo) over the depths above, median / p90 (n):");
    for (k, v) in &mut groups {
        let n = v.len();
        print!(
            "  {:<7} {:<6} {:.2} / {:.2} ({n})",
            k.0,
            k.1,
            percentile(v, 0.5),
            percentile(v, 0.9)
        );
        if let Some(o) = groups_old.get_mut(k) {
            print!(
                "   against: {:.2} / {:.2} ({})",
                percentile(o, 0.5),
                percentile(o, 0.9),
                o.len()
            );
        }
        println!();
    }
    println!(
        "copper points above the bound 4.5: {} of {}",
        n_over.0, n_over.1
    );
    if !dz_ratio.is_empty() {
        println!("\ndz new/against, median per force 1/10/30/100/1k/5k N:");
        for (k, rows) in &dz_ratio {
            print!("  {:<7} {:<6}", k.0, k.1);
            for c in 0..forces.len() {
                let mut v: Vec<f64> = rows
                    .iter()
                    .map(|r| r[c])
                    .filter(|x| x.is_finite())
                    .collect();
                if v.is_empty() {
                    print!("     -");
                } else {
                    print!(" {:.3}", percentile(&mut v, 0.5));
                }
            }
            println!(" ({} jobs)", rows.len());
        }
    }
    Ok(())
}
