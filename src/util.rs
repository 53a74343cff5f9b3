//! Small helpers shared by every stage: atomic writes, the output-file
//! error and content hashes.

use sha2::{Digest, Sha256};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Errors writing an output file or drawing a plot, shared by the stages
/// that write results (dynamics, reports).
#[derive(Debug, thiserror::Error)]
pub enum OutputFileError {
    /// Writing a file failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Drawing a plot failed.
    #[error("cannot draw {path}: {reason}")]
    Plot {
        /// The image.
        path: PathBuf,
        /// The cause (the drawing backend's message).
        reason: String,
    },
}

impl OutputFileError {
    /// `map_err` adapter: an I/O error on `path`.
    pub fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OutputFileError + '_ {
        move |source| OutputFileError::Io {
            path: path.to_owned(),
            source,
        }
    }

    /// Adapter for drawing errors on the image `path` (the backend's message).
    pub fn plot(path: &Path) -> impl Fn(String) -> OutputFileError + '_ {
        move |reason| OutputFileError::Plot {
            path: path.to_owned(),
            reason,
        }
    }
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder,
/// flushed and synced, then renamed over the target. A reader never sees a
/// half-written file, and a killed process leaves the old file intact.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir)?;
    let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    // tempfile creates 0600 files; results are meant to be shared.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// Serialises `value` as pretty JSON and writes it atomically to `path`.
pub fn atomic_write_json<T: serde::Serialize>(path: &Path, value: &T) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(std::io::Error::other)?;
    atomic_write(path, text.as_bytes())
}

/// [`atomic_write_json`], unless `path` already holds exactly that text
/// (then the file, e.g. a tracked one, is left untouched).
pub fn atomic_write_json_if_changed<T: serde::Serialize>(
    path: &Path,
    value: &T,
) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(std::io::Error::other)?;
    if std::fs::read(path).ok().as_deref() == Some(text.as_bytes()) {
        return Ok(());
    }
    atomic_write(path, text.as_bytes())
}

/// `data` as NumPy `.npy` bytes: a C-order array of `shape` with the
/// element type's little-endian dtype (`<f8` for f64, `<f4` for f32),
/// written by `npyz` (format 1.0, header padded to 64 bytes).
/// `data.len()` must equal the product of `shape`.
pub fn npy_bytes<T: npyz::AutoSerialize>(data: &[T], shape: &[u64]) -> Vec<u8> {
    use npyz::WriterBuilder;
    let mut out = Vec::with_capacity(128 + std::mem::size_of_val(data));
    let write = |out: &mut Vec<u8>| -> std::io::Result<()> {
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(out)
            .begin_nd()?;
        for x in data {
            w.push(x)?;
        }
        w.finish()
    };
    // Writing into memory fails only if data and shape disagree: a caller bug.
    write(&mut out).expect("npy data length matches its shape");
    out
}

/// Hex SHA-256 of `bytes` (content hashes of particles, jobs and libraries).
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Name of the file in an output folder that lists the entries tribo wrote
/// there, so that `--force` removes exactly those.
pub const OUT_MARKER: &str = ".tribo-output.json";

/// Extensions of the files tribo writes; with `--force`, a folder without
/// [`OUT_MARKER`] loses only files with these extensions (and folders that
/// hold nothing else).
const OWN_EXTENSIONS: [&str; 10] = [
    "json", "csv", "png", "svg", "npy", "vti", "md", "toml", "txt", "log",
];

/// Why an output folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum OutDirError {
    /// The folder already holds files and `--force` was not given.
    #[error(
        "{flag} {dir} already holds {count} entr{ies} ({examples}); pass --force to replace \
         tribo's results there, or choose a new folder",
        dir = .dir.display(),
        ies = if *.count == 1 { "y" } else { "ies" }
    )]
    Occupied {
        /// The flag that named the folder (e.g. "--out").
        flag: String,
        /// The folder.
        dir: PathBuf,
        /// How many entries it holds.
        count: usize,
        /// The first few entry names, comma separated.
        examples: String,
    },
    /// The path exists and is not a folder.
    #[error("{flag} {}: exists and is not a folder", .dir.display())]
    NotADir {
        /// The flag.
        flag: String,
        /// The path.
        dir: PathBuf,
    },
    /// The folder cannot be created, cleared or written.
    #[error("{flag} {}: cannot {action}: {source}", .dir.display())]
    Io {
        /// The flag.
        flag: String,
        /// The folder.
        dir: PathBuf,
        /// What was attempted.
        action: &'static str,
        /// The cause.
        source: std::io::Error,
    },
}

/// An output folder claimed by [`claim_out_dir`]: empty of stale results
/// and known to be writable. [`OutDir::finish`] records what was written.
#[derive(Debug)]
pub struct OutDir {
    dir: PathBuf,
    before: BTreeSet<String>,
}

fn entry_names(dir: &Path) -> std::io::Result<BTreeSet<String>> {
    let mut out = BTreeSet::new();
    for e in std::fs::read_dir(dir)? {
        let name = e?.file_name().to_string_lossy().into_owned();
        if name != OUT_MARKER {
            out.insert(name);
        }
    }
    Ok(out)
}

fn recorded_names(dir: &Path) -> BTreeSet<String> {
    std::fs::read_to_string(dir.join(OUT_MARKER))
        .ok()
        .and_then(|t| serde_json::from_str::<Vec<String>>(&t).ok())
        .map(|v| {
            v.into_iter()
                .filter(|n| !n.contains('/') && !n.contains('\\') && n != ".." && n != ".")
                .collect()
        })
        .unwrap_or_default()
}

fn has_own_extension(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| OWN_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// Whether every file below `dir` has one of tribo's extensions.
fn only_own_files(dir: &Path) -> bool {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return false;
    };
    rd.flatten().all(|e| {
        let p = e.path();
        match e.file_type() {
            Ok(t) if t.is_dir() => only_own_files(&p),
            Ok(t) if t.is_file() => has_own_extension(&p),
            _ => false,
        }
    })
}

/// Claims `dir` as the output folder of a command, before any work is
/// done: creates it, refuses it if it already holds entries (unless
/// `force`: then tribo's own earlier results are removed first, other
/// files are kept), and checks that it is writable. `flag` names the
/// option in messages.
pub fn claim_out_dir(dir: &Path, force: bool, flag: &str) -> Result<OutDir, OutDirError> {
    let io_err = |action: &'static str| {
        let flag = flag.to_owned();
        let dir = dir.to_path_buf();
        move |source| OutDirError::Io {
            flag,
            dir,
            action,
            source,
        }
    };
    if dir.exists() && !dir.is_dir() {
        return Err(OutDirError::NotADir {
            flag: flag.into(),
            dir: dir.into(),
        });
    }
    if dir.is_dir() {
        let names = entry_names(dir).map_err(io_err("list it"))?;
        if !names.is_empty() {
            if !force {
                return Err(OutDirError::Occupied {
                    flag: flag.into(),
                    dir: dir.into(),
                    count: names.len(),
                    examples: names.iter().take(3).cloned().collect::<Vec<_>>().join(", "),
                });
            }
            let recorded = recorded_names(dir);
            for n in &names {
                let p = dir.join(n);
                let own = if recorded.is_empty() {
                    if p.is_dir() {
                        only_own_files(&p)
                    } else {
                        has_own_extension(&p)
                    }
                } else {
                    recorded.contains(n)
                };
                if !own {
                    continue;
                }
                let r = if p.is_dir() && !p.is_symlink() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
                r.map_err(io_err("remove earlier results"))?;
            }
        }
    }
    std::fs::create_dir_all(dir).map_err(io_err("create it"))?;
    tempfile::NamedTempFile::new_in(dir).map_err(io_err("write in it"))?;
    let before = entry_names(dir).map_err(io_err("list it"))?;
    Ok(OutDir {
        dir: dir.to_path_buf(),
        before,
    })
}

/// Takes up `dir` again as the output folder of a command that continues
/// its own earlier, unfinished work there (nothing is removed): the entries
/// recorded in [`OUT_MARKER`] stay tribo's, [`OutDir::finish`] adds the new ones.
pub fn resume_out_dir(dir: &Path, flag: &str) -> Result<OutDir, OutDirError> {
    let names = entry_names(dir).map_err(|source| OutDirError::Io {
        flag: flag.into(),
        dir: dir.into(),
        action: "list it",
        source,
    })?;
    let recorded = recorded_names(dir);
    Ok(OutDir {
        dir: dir.to_path_buf(),
        before: names.difference(&recorded).cloned().collect(),
    })
}

impl OutDir {
    /// The folder.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// Records the entries written since [`claim_out_dir`] in
    /// [`OUT_MARKER`], so that a later `--force` removes exactly those.
    pub fn finish(&self) -> std::io::Result<()> {
        let now = entry_names(&self.dir)?;
        let mut own: BTreeSet<String> = recorded_names(&self.dir)
            .into_iter()
            .filter(|n| now.contains(n))
            .collect();
        own.extend(now.difference(&self.before).cloned());
        atomic_write_json(
            &self.dir.join(OUT_MARKER),
            &own.into_iter().collect::<Vec<_>>(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_content_and_leaves_no_temp_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.json");
        atomic_write(&p, b"one").unwrap();
        atomic_write(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn out_dir_refuses_results_and_force_clears_only_tribo_files() {
        let root = tempfile::tempdir().unwrap();
        let d = root.path().join("out");
        let o = claim_out_dir(&d, false, "--out").unwrap();
        std::fs::write(d.join("summary.json"), "{}").unwrap();
        o.finish().unwrap();
        std::fs::write(d.join("notes.private"), "mine").unwrap();
        let e = claim_out_dir(&d, false, "--out").unwrap_err().to_string();
        assert!(e.contains("--force") && e.contains("summary.json"), "{e}");
        claim_out_dir(&d, true, "--out").unwrap();
        assert!(!d.join("summary.json").exists());
        assert!(d.join("notes.private").exists());
        let f = root.path().join("file");
        std::fs::write(&f, "x").unwrap();
        assert!(matches!(
            claim_out_dir(&f, true, "--out"),
            Err(OutDirError::NotADir { .. })
        ));
    }

    #[test]
    fn sha256_of_empty_input_is_the_known_value() {
        assert_eq!(
            sha256_hex(b""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
    }
}
