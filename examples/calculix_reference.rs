//! The CalculiX reference of the rigid sphere (R = 1 mm) on copper and
//! 16MnCr5, finite strain (NLGEOM) and small strain, on a mesh ladder
//! (levels 0, 1, 2: each halves the element size at the contact), plus an
//! elastic run against Hertz. Writes results/reference/sphere-R1mm-calculix.json.
//!
//! ```sh
//! cargo run --release --example calculix_reference -- [--levels 0,1,2]
//!     [--materials copper,steel] [--kinematics finite,small] [--depth-mm 0.2]
//!     [--penalty-factors 2,10,50] [--max-increment-per-depth 0.05]
//!     [--out results/reference/sphere-R1mm-calculix.json] [--work DIR]
//! ```
//! `--penalty-factors` (K = factor·E/h0) and `--max-increment-per-depth`
//! (Δd ≤ cap·d beyond 1 µm instead of the uniform Δd ≤ d_max/100) make
//! the ladder in penalty and load increment as well as in mesh:
//! ```sh
//! cargo run --release --example calculix_reference -- --levels 0,1 --materials copper
//!     --kinematics finite --penalty-factors 10,50 --max-increment-per-depth 0.05
//!     --out results/reference/sphere-R1mm-calculix-ladder.json
//! ```
//! One ccx process at a time. F at the probe depths is interpolated in
//! (ln d, ln F) between the increments (ccx prints every increment).

use clap::Parser;
use serde::Serialize;
use std::path::PathBuf;
use tribo::fe::calculix::{run_blocking, AxiSphereModel, CcxKinematics, CcxRun};
use tribo::fe::job::Material;

#[derive(Parser)]
struct Args {
    /// Mesh levels (0 coarsest).
    #[arg(long, default_value = "0,1,2", value_delimiter = ',')]
    levels: Vec<u32>,
    /// Materials (copper, steel).
    #[arg(long, default_value = "copper,steel", value_delimiter = ',')]
    materials: Vec<String>,
    /// Kinematics (finite, small).
    #[arg(long, default_value = "finite,small", value_delimiter = ',')]
    kinematics: Vec<String>,
    /// Final depth, mm.
    #[arg(long, default_value_t = 0.2)]
    depth_mm: f64,
    /// Penalty factors (K = factor·E/h0); one run per factor.
    #[arg(long, default_value = "2", value_delimiter = ',')]
    penalty_factors: Vec<f64>,
    /// Cap on each depth increment relative to the depth reached (default:
    /// increments up to d_max/100).
    #[arg(long)]
    max_increment_per_depth: Option<f64>,
    /// Also run the elastic Hertz check (d = 0.01 mm) at each level.
    #[arg(long, default_value_t = false)]
    hertz: bool,
    /// Result file.
    #[arg(long, default_value = "results/reference/sphere-R1mm-calculix.json")]
    out: PathBuf,
    /// Folder for the job folders (default: a temp folder).
    #[arg(long)]
    work: Option<PathBuf>,
}

#[derive(Serialize)]
struct Output {
    what: &'static str,
    radius_mm: f64,
    probe_depths_mm: Vec<f64>,
    runs: Vec<CcxRun>,
    /// Hertz check: (level, d mm, F ccx N, F Hertz N).
    hertz: Vec<(u32, f64, f64, f64)>,
}

const PROBES: [f64; 5] = [0.01, 0.02, 0.05, 0.1, 0.2];

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let tmp = tempfile::tempdir()?;
    let work = a.work.clone().unwrap_or_else(|| tmp.path().to_path_buf());
    let mut out = Output {
        what: "rigid sphere on a block, CalculiX ccx CAX8 axisymmetric, surface-to-surface penalty contact",
        radius_mm: 1.0,
        probe_depths_mm: PROBES.to_vec(),
        runs: Vec::new(),
        hertz: Vec::new(),
    };
    for &level in &a.levels {
        if a.hertz {
            let el = Material::Elastic {
                e_pa: 110e9,
                nu: 0.3,
            };
            let mut m = AxiSphereModel::reference(el, CcxKinematics::Small, 1.0, 0.01, level);
            m.first_increment_mm = 0.0005;
            m.label = format!("hertz-level{level}");
            let r = run_blocking(&m, &work.join(&m.label))?;
            let es = 110e3 / (1.0 - 0.09);
            for &(d, f) in &r.curve {
                let fh = 4.0 / 3.0 * es * d.powf(1.5);
                println!(
                    "hertz level {level}: d {d} mm F {f:.5} N Hertz {fh:.5} N ({:+.2} %)",
                    100.0 * (f / fh - 1.0)
                );
                out.hertz.push((level, d, f, fh));
            }
        }
        for mat in &a.materials {
            let material = match mat.as_str() {
                "copper" => Material::copper(),
                "steel" => Material::steel_16mncr5(),
                o => anyhow::bail!("--materials: unknown `{o}` (copper, steel)"),
            };
            for kin in &a.kinematics {
                let k = match kin.as_str() {
                    "finite" => CcxKinematics::Finite,
                    "small" => CcxKinematics::Small,
                    o => anyhow::bail!("--kinematics: unknown `{o}` (finite, small)"),
                };
                for &pf in &a.penalty_factors {
                    let mut m = AxiSphereModel::reference(material, k, 1.0, a.depth_mm, level);
                    m.penalty_factor = pf;
                    m.max_increment_per_depth = a.max_increment_per_depth;
                    m.label = format!("{mat}-{kin}-level{level}-K{pf}");
                    if let Some(c) = a.max_increment_per_depth {
                        m.label += &format!("-inc{c}");
                    }
                    let r = run_blocking(&m, &work.join(&m.label))?;
                    let probes: Vec<String> = PROBES
                        .iter()
                        .map(|p| {
                            tribo::fe::calculix::force_at(&r.curve, *p)
                                .map(|f| format!("{f:.2}"))
                                .unwrap_or_else(|| "-".into())
                        })
                        .collect();
                    println!(
                    "{}: {} block elements, completed {}, {} increments, cpu {:.0} s; F at {:?} mm = {}",
                    m.label, r.mesh.block_elements, r.completed, r.increments, r.cpu_s, PROBES, probes.join(" / ")
                );
                    out.runs.push(r);
                    if let Some(p) = a.out.parent() {
                        std::fs::create_dir_all(p)?;
                    }
                    tribo::util::atomic_write_json(&a.out, &out)?;
                }
            }
        }
    }
    tribo::util::atomic_write_json(&a.out, &out)?;
    Ok(())
}
