//! Property tests (fuzzing) of the scene parser and the curve-library
//! reader on mutated copies of valid files: never a panic; an error names
//! the file with a line and column or the key at fault; whatever is
//! accepted passes every later check (the dynamics' own validation, the
//! curve table). Fixed seeds and modest case counts keep them in the
//! default test run (about a second in release).

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use std::path::Path;
use tribo::curves::eval::CurveTable;
use tribo::curves::CurveLibrary;
use tribo::scene::Scene;

fn cfg(cases: u32) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(0x7363_656e),
        failure_persistence: None,
        ..Config::default()
    }
}

const EXAMPLE_SCENE: &str = include_str!("../scenes/example.toml");
const LIBRARY: &str = include_str!("fixtures/good/library-6.json");

/// Values that break numbers, strings, arrays and enums in either file.
const NASTY: [&str; 22] = [
    "-1",
    "0",
    "-0.0",
    "1e300",
    "-1e300",
    "1e-300",
    "nan",
    "inf",
    "-inf",
    "1e8",
    "3",
    "0.5",
    "\"\"",
    "\"../x\"",
    "\"banana\"",
    "[]",
    "[1, 2, 3]",
    "[nan, 0]",
    "true",
    "{}",
    "null",
    "18446744073709551616",
];

/// The scene text with one mutation applied.
fn mutate_scene(text: &str, op: usize, line: usize, pick: usize, pos: usize, byte: u8) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let i = line % lines.len();
    let mut out: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
    match op % 5 {
        // Replace the value of an assignment.
        0 => {
            if let Some(eq) = out[i].find('=') {
                out[i] = format!("{}= {}", &out[i][..eq], NASTY[pick % NASTY.len()]);
            }
        }
        // Drop a line.
        1 => {
            out.remove(i);
        }
        // Duplicate a line (duplicate keys, tables).
        2 => {
            let l = out[i].clone();
            out.insert(i, l);
        }
        // Uncomment a line (commented-out keys and prose become TOML).
        3 => {
            out[i] = out[i].trim_start_matches(['#', ' ']).to_string();
        }
        // Overwrite one byte anywhere (may break UTF-8: then lossy).
        _ => {
            let mut bytes = out.join("\n").into_bytes();
            let p = pos % bytes.len();
            bytes[p] = byte;
            return String::from_utf8_lossy(&bytes).into_owned();
        }
    }
    out.join("\n")
}

/// An error of the scene parser must point at the text: `origin:line:col`
/// or a named key.
fn names_line_or_key(e: &str) -> bool {
    e.starts_with("fuzz.toml:")
        && (e.contains("invalid value of `") || e[10..].starts_with(|c: char| c.is_ascii_digit()))
}

proptest! {
    #![proptest_config(cfg(400))]

    #[test]
    fn scene_parser_never_panics_and_accepts_only_runnable_scenes(
        ops in proptest::collection::vec((0usize..5, 0usize..400, 0usize..64, 0usize..20000, any::<u8>()), 1..4)
    ) {
        let mut text = EXAMPLE_SCENE.to_string();
        for (op, line, pick, pos, byte) in ops {
            text = mutate_scene(&text, op, line, pick, pos, byte);
        }
        match Scene::parse(&text, "fuzz.toml", "fuzz") {
            Ok(scene) => {
                // Accepted means runnable: the dynamics accepts the
                // configuration and the scene survives its own round trip.
                prop_assert!(scene.sim_config().validate().is_ok(), "{:?}", scene.sim_config().validate());
                let again = Scene::parse(&scene.to_toml_string(), "round-trip.toml", "x");
                prop_assert_eq!(again.ok(), Some(scene));
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(names_line_or_key(&msg), "error names no line or key: {msg}");
            }
        }
    }

    #[test]
    fn library_reader_never_panics_and_accepts_only_valid_libraries(
        pick in 0usize..64,
        target in 0usize..100_000,
        op in 0usize..3,
        byte in any::<u8>(),
    ) {
        // Mutate one JSON value (a number, string or array element), drop
        // one line, or overwrite one byte.
        let lines: Vec<&str> = LIBRARY.lines().collect();
        let i = target % lines.len();
        let text = match op {
            0 => {
                let l = lines[i];
                let ws = l.len() - l.trim_start().len();
                let (head, comma) = match l.find(": ") {
                    Some(c) => (l[..c + 2].to_string(), ""),
                    None => (l[..ws].to_string(), ""),
                };
                let tail = if l.trim_end().ends_with(',') { "," } else { comma };
                let mut out: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
                out[i] = format!("{head}{}{tail}", NASTY[pick % NASTY.len()]);
                out.join("\n")
            }
            1 => {
                let mut out = lines.clone();
                out.remove(i);
                out.join("\n")
            }
            _ => {
                let mut b = LIBRARY.as_bytes().to_vec();
                let p = target % b.len();
                b[p] = byte;
                String::from_utf8_lossy(&b).into_owned()
            }
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("lib.json");
        std::fs::write(&path, &text).unwrap();
        match CurveLibrary::load(&path) {
            Ok(lib) => {
                prop_assert!(lib.validate("again").is_ok());
                // An accepted library builds a table and evaluates.
                let table = CurveTable::new(&lib, "fuzz");
                prop_assert!(table.is_ok(), "{:?}", table.err());
                let table = table.unwrap();
                let c = table.curve_at(&nalgebra::Vector3::new(0.3, -0.2, 0.93).normalize(), &mut 0);
                let h0 = c.h0_m();
                prop_assert!(h0.is_finite() && h0 > 0.0);
                let f = c.force_load_n(0.99 * h0, &mut 0).force_n;
                prop_assert!(f.is_finite() && f >= 0.0);
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.contains(&path.display().to_string()), "error names no file: {msg}");
            }
        }
    }
}

#[test]
fn the_unmutated_inputs_are_accepted() {
    assert!(Scene::parse(EXAMPLE_SCENE, "fuzz.toml", "fuzz").is_ok());
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("lib.json");
    std::fs::write(&p, LIBRARY).unwrap();
    assert!(CurveLibrary::load(Path::new(&p)).is_ok());
}
