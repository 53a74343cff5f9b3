//! The command line as a user meets it: every subcommand's `--help` states
//! each flag's default and unit without internal type names or citations of
//! documents outside the repository, and every command that reads a mesh
//! takes the same `--units m|mm|um`.

use std::path::Path;
use std::process::{Command, Output};

const SUBCOMMANDS: [&str; 8] = [
    "particle",
    "doctor",
    "fe-prepare",
    "fe-run",
    "simulate",
    "run",
    "doe",
    "accuracy",
];

fn tribo(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tribo"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the tribo binary runs")
}

fn help(sub: &str) -> String {
    let o = tribo(&[sub, "--help"], Path::new(env!("CARGO_MANIFEST_DIR")));
    assert!(o.status.success(), "tribo {sub} --help failed");
    String::from_utf8(o.stdout).unwrap()
}

/// The option blocks of a clap help text: the `--flag` line and its
/// description lines, up to the next option.
fn options(text: &str) -> Vec<String> {
    let mut blocks: Vec<String> = Vec::new();
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with("--") || (t.starts_with('-') && t.len() > 1 && !t.starts_with("- ")) {
            blocks.push(line.to_owned());
        } else if let Some(b) = blocks.last_mut() {
            b.push('\n');
            b.push_str(line);
        }
    }
    blocks
}

#[test]
fn help_texts_cite_no_outside_spec_and_no_internal_types() {
    for sub in SUBCOMMANDS {
        let h = help(sub);
        assert!(!h.contains("SPEC"), "tribo {sub} --help cites SPEC:\n{h}");
        assert!(
            !h.contains("::"),
            "tribo {sub} --help names an internal path:\n{h}"
        );
        assert!(
            !h.contains("SimConfig"),
            "tribo {sub} --help names a type:\n{h}"
        );
    }
}

/// Every option of `tribo simulate` that takes a value says its default.
#[test]
fn simulate_help_states_every_default() {
    let h = help("simulate");
    for block in options(&h) {
        let flag = block.split_whitespace().next().unwrap().to_owned();
        // Flags without a value, required values and alternatives to a default.
        if [
            "-h,",
            "--help",
            "--out",
            "--analytic-library",
            "--config",
            "--force",
            "--strict",
        ]
        .contains(&flag.as_str())
        {
            continue;
        }
        assert!(
            block.contains("[default:"),
            "simulate {flag} has no default in --help:\n{block}"
        );
    }
    for (flag, default) in [
        ("--np", "30"),
        ("--vt", "0.12"),
        ("--fg", "300"),
        ("--travel", "0.5"),
        ("--rtol", "1e-5"),
        ("--output-dt", "2e-4"),
    ] {
        let block = options(&h)
            .into_iter()
            .find(|b| b.trim_start().starts_with(flag))
            .unwrap_or_else(|| panic!("{flag} missing from simulate --help"));
        assert!(
            block.contains(&format!("[default: {default}]")),
            "{flag}: {block}"
        );
    }
}

/// The defaults printed by `simulate --help` are the ones the dynamics uses.
#[test]
fn simulate_help_defaults_match_the_model_defaults() {
    let c = tribo::dynamics::SimConfig::default();
    assert_eq!(c.n_particles, 30);
    assert_eq!(c.v_t_m_per_s, 0.12);
    assert_eq!(c.f_g_n, 300.0);
    assert_eq!(c.travel_m, 0.5);
    assert_eq!(c.seed, 1);
    assert_eq!(c.rtol, 1e-5);
    assert_eq!(c.output_dt_s, 2e-4);
    assert_eq!(c.settle_travel_m, 0.0);
}

#[test]
fn every_mesh_reading_command_takes_the_same_units_flag() {
    for sub in ["particle", "fe-prepare", "simulate"] {
        let h = help(sub);
        let block = options(&h)
            .into_iter()
            .find(|b| b.trim_start().starts_with("--units"))
            .unwrap_or_else(|| panic!("tribo {sub} has no --units:\n{h}"));
        assert!(
            block.contains("[default: m]") && block.contains("mm") && block.contains("um"),
            "tribo {sub} --units: {block}"
        );
    }
    assert!(
        !help("particle").contains("--scale"),
        "particle still has --scale"
    );
    let dir = tempfile::tempdir().unwrap();
    let o = tribo(&["particle", "x.stl", "--units", "furlong"], dir.path());
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("furlong") && err.contains("mm") && err.contains("um"),
        "{err}"
    );
}

/// A mesh written in mm and read with `--units mm` is the same particle as
/// the built-in one (h_p range equal), and the default output folder is
/// under `out/`, not inside the tracked tree.
#[test]
fn particle_in_mm_with_units_mm_is_the_builtin_particle() {
    let dir = tempfile::tempdir().unwrap();
    let m_path = dir.path().join("example-m.stl");
    let o = tribo(
        &["particle", "--write-example", m_path.to_str().unwrap()],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Scale every vertex coordinate to mm.
    let text = std::fs::read_to_string(&m_path).unwrap();
    let mm: String = text
        .lines()
        .map(|l| {
            let t = l.trim_start();
            if let Some(rest) = t.strip_prefix("vertex ") {
                let v: Vec<f64> = rest
                    .split_whitespace()
                    .map(|x| x.parse::<f64>().unwrap() * 1e3)
                    .collect();
                format!("vertex {:e} {:e} {:e}\n", v[0], v[1], v[2])
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(dir.path().join("example-mm.stl"), mm).unwrap();
    let run = |args: &[&str]| -> serde_json::Value {
        let o = tribo(args, dir.path());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let builtin = run(&["particle", "--builtin", "example", "--json"]);
    let in_mm = run(&["particle", "example-mm.stl", "--units", "mm", "--json"]);
    for k in ["h_min_m", "h_max_m"] {
        let (a, b) = (builtin[k].as_f64().unwrap(), in_mm[k].as_f64().unwrap());
        assert!(
            (a - b).abs() <= 1e-9 * a,
            "{k}: builtin {a} m, mm file {b} m"
        );
    }
    assert!(dir
        .path()
        .join("out/particle-example/orientations.json")
        .exists());
}

#[test]
fn accuracy_writes_outside_the_tracked_results_by_default() {
    let h = help("accuracy");
    let block = options(&h)
        .into_iter()
        .find(|b| b.trim_start().starts_with("--out"))
        .unwrap();
    assert!(block.contains("[default: out/accuracy]"), "{block}");
}

#[test]
fn fe_prepare_defaults_to_dolfinx() {
    let h = help("fe-prepare");
    let block = options(&h)
        .into_iter()
        .find(|b| b.trim_start().starts_with("--solver"))
        .unwrap();
    assert!(block.contains("[default: dolfinx]"), "{block}");
    assert!(!block.contains("cuts steps"), "{block}");
}
