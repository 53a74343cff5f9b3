//! Scanned-grain benchmark: time (wall and process CPU) and peak resident
//! memory of every particle stage for meshes of 10⁴ to 2·10⁶ triangles
//! (sphere, noisy sphere, rock-like noisy ellipsoid, generated here):
//! STL parse + weld + validation, convex hull, support-orientation search
//! (with persistence simplification), and `fe-prepare` planning up to the
//! written manifest (FreeFEM decks, no FE run).
//! Prints one table; run `cargo bench --bench scanned_grains` (add sizes in
//! triangles as arguments to run a subset, e.g. `-- 10000 100000`;
//! `TRIBO_BENCH_SHAPES=sphere,rock` picks shapes and
//! `TRIBO_BENCH_WRITE_STL=DIR` also writes each mesh there as binary STL).

use nalgebra::Vector3;
use std::path::Path;
use std::time::Instant;
use tribo::fe::levels::AccuracyLevel;
use tribo::fe::prepare::{backend_by_name, prepare, PrepareOptions};
use tribo::particle::io::stl_binary_bytes;
use tribo::particle::shapes::geodesic_star_mesh;
use tribo::particle::support::{support_orientations_with, SupportOptions};
use tribo::particle::Particle;

/// Process CPU time (user + system), s.
fn cpu_s() -> f64 {
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage writes into the zeroed struct we own.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(ru.ru_utime) + t(ru.ru_stime)
}

/// Peak resident set since the last [`reset_peak`], MB (VmHWM).
fn peak_mb() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse::<f64>().ok())
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

/// Resets the peak-RSS counter (Linux: writing 5 to clear_refs).
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

struct Stage {
    wall_s: f64,
    cpu_s: f64,
    peak_mb: f64,
}

fn stage<T>(f: impl FnOnce() -> T) -> (T, Stage) {
    reset_peak();
    let (w0, c0) = (Instant::now(), cpu_s());
    let v = f();
    let s = Stage {
        wall_s: w0.elapsed().as_secs_f64(),
        cpu_s: cpu_s() - c0,
        peak_mb: peak_mb(),
    };
    (v, s)
}

/// Deterministic value in [−1, 1] from a direction (hash of its bits).
fn hash_noise(u: &Vector3<f64>) -> f64 {
    let mut x = u.x.to_bits() ^ u.y.to_bits().rotate_left(21) ^ u.z.to_bits().rotate_left(42);
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51afd7ed558ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ceb9fe1a85ec53);
    x ^= x >> 33;
    (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// The three test grains (radius functions, m): a sphere of radius 1.5 mm,
/// the same with 0.2 % per-vertex radial noise (a scan), and a rock: a
/// 2.4 × 1.7 × 1.1 mm ellipsoid with eight smooth 4 % bumps and 0.2 %
/// noise.
/// Radius of a grain along a unit direction, m.
type RadiusFn = Box<dyn Fn(&Vector3<f64>) -> f64>;

fn shape(kind: &str) -> RadiusFn {
    match kind {
        "sphere" => Box::new(|_| 1.5e-3),
        "noisy-sphere" => Box::new(|u| 1.5e-3 * (1.0 + 0.002 * hash_noise(u))),
        _ => {
            let bumps: Vec<Vector3<f64>> = (0..8)
                .map(|k| {
                    let a = k as f64 * 2.399_963;
                    let z = 1.0 - (2 * k + 1) as f64 / 8.0;
                    let rho = (1.0 - z * z).sqrt();
                    Vector3::new(rho * a.cos(), rho * a.sin(), z)
                })
                .collect();
            Box::new(move |u| {
                let e = Vector3::new(u.x / 2.4e-3, u.y / 1.7e-3, u.z / 1.1e-3).norm();
                let bump: f64 = bumps
                    .iter()
                    .enumerate()
                    .map(|(k, d)| {
                        let s = if k % 2 == 0 { 0.04 } else { -0.03 };
                        s * (-(1.0 - u.dot(d)) / 0.08).exp()
                    })
                    .sum();
                (1.0 + bump + 0.002 * hash_noise(u)) / e
            })
        }
    }
}

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![10_000, 100_000, 1_000_000, 2_000_000]
    } else {
        sizes
    };
    let kinds: Vec<String> = std::env::var("TRIBO_BENCH_SHAPES")
        .map(|s| s.split(',').map(str::to_owned).collect())
        .unwrap_or_else(|_| vec!["sphere".into(), "noisy-sphere".into(), "rock".into()]);
    let tmp = tempfile::tempdir().expect("temporary folder");
    let backend = backend_by_name("freefem").expect("freefem backend");
    println!(
        "{:<13} {:>9} {:>8} | {:>22} | {:>22} | {:>22} | {:>22} | result",
        "shape",
        "triangles",
        "hull V",
        "load: wall/CPU s, MB",
        "hull: wall/CPU s, MB",
        "support: wall/CPU s,MB",
        "prepare: wall/CPU s,MB"
    );
    for &target in &sizes {
        let freq = ((target as f64 / 20.0).sqrt().round() as u32).max(1);
        for kind in &kinds {
            let (v, t) = geodesic_star_mesh(freq, shape(kind));
            let n_tri = t.len();
            let bytes = stl_binary_bytes("bench", &v, &t);
            if let Ok(dir) = std::env::var("TRIBO_BENCH_WRITE_STL") {
                let f = Path::new(&dir).join(format!("{kind}-{n_tri}.stl"));
                std::fs::write(&f, &bytes).expect("writing the STL");
            }
            drop((v, t));
            let path = Path::new("grain.stl");
            let ((p, _warn), s_load) =
                stage(|| Particle::from_file_bytes(path, &bytes).expect("valid mesh"));
            drop(bytes);
            let (hull, s_hull) = stage(|| p.convex_support().expect("hull"));
            let n_hull = hull.points.len();
            drop(hull);
            let ((set, report), s_sup) =
                stage(|| support_orientations_with(&p, 0, &SupportOptions::default()));
            let mut opts = PrepareOptions::new(AccuracyLevel::Draft);
            opts.out_dir = tmp.path().join(format!("{kind}-{n_tri}"));
            let (summary, s_prep) =
                stage(|| prepare(&p, backend.as_ref(), &opts).expect("fe-prepare"));
            let fmt = |s: &Stage| format!("{:7.2}/{:6.2} {:6.0}", s.wall_s, s.cpu_s, s.peak_mb);
            println!(
                "{:<13} {:>9} {:>8} | {:>22} | {:>22} | {:>22} | {:>22} | {} pairs ({} max {} min {} saddle, Morse {}), grid critical points {} → {}, {} jobs",
                kind,
                n_tri,
                n_hull,
                fmt(&s_load),
                fmt(&s_hull),
                fmt(&s_sup),
                fmt(&s_prep),
                set.orientations.len() / 2,
                set.n_max,
                set.n_min,
                set.n_saddle,
                set.morse,
                report.discrete.iter().sum::<usize>(),
                report.kept_detections,
                summary.manifest.jobs.len()
            );
        }
    }
}
