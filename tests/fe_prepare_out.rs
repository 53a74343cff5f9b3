//! `tribo fe-prepare --out`: the project root. A non-empty folder that is
//! not a tribo project is refused before any work unless `--force`
//! (which removes nothing); a project root is re-prepared as usual.

use std::path::Path;
use std::process::{Command, Output};

fn fe_prepare(out: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tribo"))
        .args([
            "fe-prepare",
            "--builtin",
            "example",
            "--solver",
            "freefem",
            "--out",
        ])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn a_foreign_out_folder_needs_force_and_a_project_root_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("home");
    std::fs::create_dir_all(out.join("photos")).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();

    let o = fe_prepare(&out, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("holds 2 other entries (notes.txt, photos)")
            && err.contains("not a tribo project")
            && err.contains("--force"),
        "{err}"
    );
    assert!(!out.join("solver_decks").exists(), "nothing written");

    // A file is no project root.
    let file = dir.path().join("file");
    std::fs::write(&file, "x").unwrap();
    let o = fe_prepare(&file, &[]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a folder"));

    // --force prepares there and keeps the other files.
    let o = fe_prepare(&out, &["--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let manifest = out.join("solver_decks/example/draft-freefem/manifest.json");
    assert!(manifest.is_file());
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );

    // Now a project root (solver_decks/): re-preparing needs no --force.
    let o = fe_prepare(&out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
