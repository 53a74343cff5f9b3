//! `tribo particle`: load and validate a particle, find its support
//! orientations (docs/model.md §1.1), write `orientations.json` and `height-map.png`.

use anyhow::{bail, Context};
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use tribo::particle::example::example_stl_text;
use tribo::particle::support::{support_orientations_with, Persistence, SupportOptions};
use tribo::particle::Particle;

/// Arguments of `tribo particle`.
#[derive(Args, Debug)]
pub struct ParticleArgs {
    /// Particle mesh (STL or OBJ, body frame); coordinates in `--units`.
    pub file: Option<PathBuf>,
    /// Use a built-in particle instead of a file ("example").
    #[arg(long, conflicts_with = "file")]
    pub builtin: Option<String>,
    /// Length unit of the mesh file.
    #[arg(long, value_enum, default_value = "m")]
    pub units: super::LengthUnit,
    /// Extra well-spread antipodal pairs of orientations to add.
    #[arg(long, default_value_t = 0)]
    pub extra: usize,
    /// Output folder for orientations.json and height-map.png
    /// [default: out/particle-<name>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also print the orientation set as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Sample directions on the sphere for the critical-point search.
    #[arg(long, default_value_t = SupportOptions::default().n_samples)]
    pub samples: usize,
    /// Merge detections closer than this angle, degrees (0: none).
    #[arg(long, default_value_t = 0.0)]
    pub merge_deg: f64,
    /// Persistence threshold of the support orientations: critical pairs
    /// of h_p whose heights differ by less are merged away. A percentage of
    /// the largest height ("0.1%") or a length ("5um", "0.005mm").
    #[arg(long, default_value_t = Persistence::DEFAULT, value_parser = Persistence::parse)]
    pub persistence: Persistence,
    /// Orientation budget: at most this many antipodal pairs of critical
    /// points (further pairs are merged in order of persistence).
    #[arg(long, default_value_t = SupportOptions::DEFAULT_MAX_PAIRS)]
    pub max_pairs: usize,
    /// Use the mesh's convex hull as the particle (for a non-convex or
    /// multi-body mesh, which is otherwise refused or warned about).
    #[arg(long)]
    pub on_hull: bool,
    /// Use the sampling search even for hulls small enough for the exact
    /// exhaustive one.
    #[arg(long)]
    pub no_exhaustive: bool,
    /// Write the built-in example particle's mesh to this path and exit
    /// (reproduces meshes/example-particle.stl).
    #[arg(long, value_name = "PATH")]
    pub write_example: Option<PathBuf>,
    /// Replace tribo's earlier results in the output folder (other files
    /// there are kept); without it a folder that holds anything is refused.
    #[arg(long)]
    pub force: bool,
}

/// Runs `tribo particle`.
pub fn run(a: ParticleArgs) -> anyhow::Result<()> {
    if let Some(path) = &a.write_example {
        tribo::util::atomic_write(path, example_stl_text().as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote the example particle to {}", path.display());
        return Ok(());
    }
    let (p, warnings) = match (&a.file, a.builtin.as_deref()) {
        (Some(f), None) => {
            let (p, mut w) = Particle::load_scaled(f, a.units.metres())?;
            let (p, w2) = p.checked_shape(f, a.on_hull, "--on-hull")?;
            w.extend(w2);
            (p, w)
        }
        (None, Some("example")) => (Particle::builtin_example(), Vec::new()),
        (None, Some(other)) => bail!("unknown built-in particle {other:?} (available: example)"),
        _ => bail!("give a mesh FILE or --builtin example"),
    };
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    tribo::ranges::SUPPORT_SAMPLES.check_count_as("--samples", a.samples)?;
    tribo::ranges::MAX_PAIRS.check_count_as("--max-pairs", a.max_pairs)?;
    if !(a.merge_deg.is_finite() && (0.0..=90.0).contains(&a.merge_deg)) {
        bail!("--merge-deg {}: must lie in [0, 90] degrees", a.merge_deg);
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("particle-{}", p.name)));
    let out_dir = tribo::util::claim_out_dir(&out, a.force, "--out")?;
    let opt = SupportOptions {
        n_samples: a.samples,
        merge_angle_rad: a.merge_deg.to_radians(),
        exhaustive_max_vertices: if a.no_exhaustive {
            0
        } else {
            SupportOptions::default().exhaustive_max_vertices
        },
        persistence: a.persistence,
        max_pairs: a.max_pairs,
    };
    let t0 = std::time::Instant::now();
    let (set, stats) = support_orientations_with(&p, a.extra, &opt);
    let elapsed = t0.elapsed();
    let simp = &stats.simplification;
    let obj = json!({
        "particle": p.name,
        "hash": p.hash,
        "h_min_m": set.h_min_m,
        "h_max_m": set.h_max_m,
        "counts": {"max": set.n_max, "min": set.n_min, "saddle": set.n_saddle, "extra": set.n_extra},
        "morse": set.morse,
        "method": if stats.exhaustive { "exhaustive" } else { "sampling" },
        "simplification": {
            "persistence": a.persistence.to_string(),
            "threshold_m": simp.threshold_m,
            "effective_threshold_m": simp.effective_threshold_m,
            "max_pairs": simp.max_pairs,
            "budget_bound": simp.budget_bound,
            "grid_pairs_before": {"max": simp.before[0], "min": simp.before[1], "saddle": simp.before[2]},
            "grid_pairs_after": {"max": simp.after[0], "min": simp.after[1], "saddle": simp.after[2]},
            "largest_cancelled_persistence_m": simp.largest_cancelled_m,
            "smallest_kept_persistence_m": if simp.smallest_kept_m.is_finite() { json!(simp.smallest_kept_m) } else { json!(null) },
            "h_p_interpolation_error_m": if stats.h_p_interp_error_m.is_finite() { json!(stats.h_p_interp_error_m) } else { json!(null) },
            "cancelled": simp.cancelled.iter().map(|c| json!({
                "kind": c.kind,
                "extremum_r": [c.extremum_r.x, c.extremum_r.y, c.extremum_r.z],
                "saddle_r": [c.saddle_r.x, c.saddle_r.y, c.saddle_r.z],
                "persistence_m": c.persistence_m,
            })).collect::<Vec<_>>(),
        },
        "orientations": set.orientations.iter().map(|o| json!({
            "r": [o.r_body.x, o.r_body.y, o.r_body.z],
            "alpha": o.alpha,
            "beta": o.beta,
            "h_p_m": o.h_p_m,
            "kind": o.kind,
        })).collect::<Vec<_>>(),
    });
    let json_path = out.join("orientations.json");
    tribo::util::atomic_write_json(&json_path, &obj)
        .with_context(|| format!("writing {}", json_path.display()))?;
    let png = out.join("height-map.png");
    let hull = p.convex_support()?;
    tribo::particle::plot::height_map_png(
        &hull,
        &set,
        &format!("particle height h_p: {}", p.name),
        &png,
    )?;
    out_dir.finish()?;
    if a.json {
        use std::io::Write as _;
        // A closed pipe (e.g. `| head`) is not an error worth a panic.
        let mut out = std::io::stdout().lock();
        match writeln!(out, "{}", serde_json::to_string_pretty(&obj)?) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
            r => r?,
        }
    }
    eprintln!(
        "{}: {} vertices, {} triangles, volume {:.4e} m³; h_p from {:.4} mm to {:.4} mm",
        p.name,
        p.vertices_body_m.len(),
        p.triangles.len(),
        p.volume_m3(),
        set.h_min_m * 1e3,
        set.h_max_m * 1e3
    );
    eprintln!(
        "support orientations: {} max, {} min, {} saddle, {} extra; Morse #max − #saddle + #min = {} \
         ({} search, {:.1} ms; grid detections max/min/saddle {:?}, {} dropped, {} merged)",
        set.n_max,
        set.n_min,
        set.n_saddle,
        set.n_extra,
        set.morse,
        if stats.exhaustive { "exhaustive" } else { "sampling" },
        elapsed.as_secs_f64() * 1e3,
        stats.discrete,
        stats.dropped,
        stats.merged
    );
    let pairs = |c: [usize; 3]| format!("{} max, {} min, {} saddle", c[0], c[1], c[2]);
    eprintln!(
        "persistence simplification ({}{}, budget {} pairs): grid critical pairs {} → {}; {} pair(s) \
         merged{}, largest persistence merged {:.3} µm; h_p interpolation error from the set {:.3} µm",
        a.persistence,
        if simp.budget_bound {
            format!(" raised to {:.3} µm by the budget", simp.effective_threshold_m * 1e6)
        } else {
            String::new()
        },
        simp.max_pairs,
        pairs(simp.before),
        pairs(simp.after),
        simp.cancelled.len(),
        if simp.cancelled.is_empty() { "" } else { " (listed in orientations.json)" },
        simp.largest_cancelled_m * 1e6,
        stats.h_p_interp_error_m * 1e6
    );
    if set.morse != 2 {
        eprintln!(
            "warning: Morse count {} ≠ 2: critical points missed or degenerate",
            set.morse
        );
    }
    eprintln!("wrote {} and {}", json_path.display(), png.display());
    Ok(())
}
