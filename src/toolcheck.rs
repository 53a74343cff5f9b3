//! Detection of the external tools the FE stage drives (gmsh, FreeFEM with
//! its msh3 plugin, Debian's Python with dolfinx, meshio and h5py, OpenBLAS),
//! with the exact `apt-get` command for whatever is missing. Used by
//! `tribo doctor` and by the FE backends ([`require`]) so that a missing
//! solver fails with the command that installs it.

use std::path::{Path, PathBuf};
use std::process::Command;
use thiserror::Error;

/// The Python interpreter that has dolfinx and meshio (Debian's, not a
/// pyenv shim first on PATH).
pub const PYTHON: &str = "/usr/bin/python3";
/// Where Debian's libfreefem++ puts the FreeFEM plugins (msh3.so, gmsh.so);
/// the shipped .pref points elsewhere, so set `FF_LOADPATH` to this.
pub const FREEFEM_PLUGIN_DIR: &str = "/usr/lib/freefem++";
/// OpenBLAS (pthread build) library folder; put it first in
/// `LD_LIBRARY_PATH` of solver processes.
pub const OPENBLAS_DIR: &str = "/usr/lib/x86_64-linux-gnu/openblas-pthread";

/// One checked component.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ToolStatus {
    /// Short name ("gmsh", "FreeFem++", "msh3", "dolfinx", "meshio", "h5py", "openblas").
    pub name: &'static str,
    /// What it is needed for.
    pub purpose: &'static str,
    /// Where it was found (executable, plugin or module path), if found.
    pub location: Option<PathBuf>,
    /// Version string, when it could be read.
    pub version: Option<String>,
    /// Debian package that provides it.
    pub apt_package: &'static str,
}

impl ToolStatus {
    /// Whether the component is present.
    pub fn found(&self) -> bool {
        self.location.is_some()
    }
}

/// A required tool is missing.
#[derive(Debug, Error)]
#[error(
    "{name} ({purpose}) was not found; install it with:\n  {command}\n(run `tribo doctor` \
     for every tool)"
)]
pub struct ToolError {
    /// The tool's short name.
    pub name: String,
    /// What it is needed for.
    pub purpose: String,
    /// The install command.
    pub command: String,
}

/// The exact install command for `packages` (Debian bookworm, as root).
pub fn apt_install_command(packages: &[&str]) -> String {
    format!(
        "apt-get update && apt-get install -y --no-install-recommends {}",
        packages.join(" ")
    )
}

/// First executable called `name` on PATH (or `name` itself if it is a path).
pub fn find_in_path(name: &str) -> Option<PathBuf> {
    let p = Path::new(name);
    if p.components().count() > 1 {
        return is_executable(p).then(|| p.to_path_buf());
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|c| is_executable(c))
}

fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p)
        .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        .unwrap_or(false)
}

/// Runs `exe args…` and returns stdout+stderr, or None if it cannot run.
fn output_of(exe: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new(exe).args(args).output().ok()?;
    let mut s = String::from_utf8_lossy(&out.stdout).into_owned();
    s.push_str(&String::from_utf8_lossy(&out.stderr));
    Some(s)
}

/// gmsh: the mesher of the FE blocks.
pub fn check_gmsh() -> ToolStatus {
    let location = find_in_path("gmsh");
    let version = location
        .as_deref()
        .and_then(|e| output_of(e, &["--version"]))
        .and_then(|s| {
            s.lines()
                .find(|l| !l.trim().is_empty())
                .map(|l| l.trim().to_string())
        });
    ToolStatus {
        name: "gmsh",
        purpose: "meshing the indentation blocks",
        location,
        version,
        apt_package: "gmsh",
    }
}

/// FreeFem++: the FreeFEM indentation backend.
pub fn check_freefem() -> ToolStatus {
    let location = find_in_path("FreeFem++");
    // The banner of `FreeFem++ -nw` (no script) names the version.
    let version = location
        .as_deref()
        .and_then(|e| output_of(e, &["-nw"]))
        .and_then(|s| {
            s.lines()
                .find(|l| l.contains("version"))
                .and_then(|l| l.split("version").nth(1))
                .map(|v| v.split_whitespace().next().unwrap_or("").to_string())
        });
    ToolStatus {
        name: "FreeFem++",
        purpose: "FreeFEM indentation backend",
        location,
        version,
        apt_package: "freefem++",
    }
}

/// The FreeFEM msh3 plugin (libfreefem++), looked up in `FF_LOADPATH`
/// (if set) and in [`FREEFEM_PLUGIN_DIR`].
pub fn check_freefem_msh3() -> ToolStatus {
    let mut dirs: Vec<PathBuf> = std::env::var_os("FF_LOADPATH")
        .map(|v| std::env::split_paths(&v).collect())
        .unwrap_or_default();
    dirs.push(PathBuf::from(FREEFEM_PLUGIN_DIR));
    let location = dirs.iter().map(|d| d.join("msh3.so")).find(|p| p.is_file());
    ToolStatus {
        name: "msh3",
        purpose: "FreeFEM 3-D meshes (`load \"msh3\"`; set FF_LOADPATH=/usr/lib/freefem++)",
        location,
        version: None,
        apt_package: "libfreefem++",
    }
}

/// A module of Debian's Python ([`PYTHON`]): location and `__version__`.
pub fn check_python_module(
    module: &'static str,
    purpose: &'static str,
    apt_package: &'static str,
) -> ToolStatus {
    let py = Path::new(PYTHON);
    let script = format!(
        "import {module} as m; print(getattr(m, '__file__', '?')); print(getattr(m, '__version__', '?'))"
    );
    let (location, version) = if py.is_file() {
        match Command::new(py).args(["-c", &script]).output() {
            Ok(o) if o.status.success() => {
                let s = String::from_utf8_lossy(&o.stdout).into_owned();
                let mut l = s.lines();
                (
                    l.next().map(PathBuf::from),
                    l.next().map(|v| v.trim().to_string()),
                )
            }
            _ => (None, None),
        }
    } else {
        (None, None)
    };
    ToolStatus {
        name: module,
        purpose,
        location,
        version,
        apt_package,
    }
}

/// OpenBLAS (pthread build), 2–5× faster direct solves than reference BLAS.
pub fn check_openblas() -> ToolStatus {
    let dir = Path::new(OPENBLAS_DIR);
    let location = ["libblas.so.3", "libopenblas.so.0"]
        .iter()
        .map(|f| dir.join(f))
        .find(|p| p.exists())
        .map(|_| dir.to_path_buf());
    ToolStatus {
        name: "openblas",
        purpose: "fast BLAS for the solvers (LD_LIBRARY_PATH, OPENBLAS_NUM_THREADS=1)",
        location,
        version: None,
        apt_package: "libopenblas0-pthread",
    }
}

/// Every component, in the order `tribo doctor` prints them.
pub fn check_all() -> Vec<ToolStatus> {
    vec![
        check_gmsh(),
        check_freefem(),
        check_freefem_msh3(),
        check_python_module("dolfinx", "FEniCSx indentation backend", "python3-dolfinx"),
        check_python_module("meshio", "gmsh → XDMF mesh conversion", "python3-meshio"),
        check_python_module("h5py", "XDMF/HDF5 output of meshio", "python3-h5py"),
        check_openblas(),
    ]
}

/// Checks one component by name ("gmsh", "FreeFem++" or "freefem", "msh3",
/// "dolfinx", "meshio", "h5py", "openblas"); Err names the install command.
/// Returns the component's location.
pub fn require(name: &str) -> Result<PathBuf, ToolError> {
    let st = match name.to_ascii_lowercase().as_str() {
        "gmsh" => check_gmsh(),
        "freefem++" | "freefem" => check_freefem(),
        "msh3" => check_freefem_msh3(),
        "dolfinx" => {
            check_python_module("dolfinx", "FEniCSx indentation backend", "python3-dolfinx")
        }
        "meshio" => check_python_module("meshio", "gmsh → XDMF mesh conversion", "python3-meshio"),
        "h5py" => check_python_module("h5py", "XDMF/HDF5 output of meshio", "python3-h5py"),
        "openblas" => check_openblas(),
        _ => {
            return Err(ToolError {
                name: name.to_string(),
                purpose: "unknown tool".to_string(),
                command: "(no such tool known to tribo; see `tribo doctor`)".to_string(),
            })
        }
    };
    st.location.clone().ok_or_else(|| ToolError {
        name: st.name.to_string(),
        purpose: st.purpose.to_string(),
        command: apt_install_command(&[st.apt_package]),
    })
}

/// The install command for every missing component of `statuses`, or None
/// when all are present.
pub fn install_command_for_missing(statuses: &[ToolStatus]) -> Option<String> {
    let mut pkgs: Vec<&str> = statuses
        .iter()
        .filter(|s| !s.found())
        .map(|s| s.apt_package)
        .collect();
    pkgs.dedup();
    (!pkgs.is_empty()).then(|| apt_install_command(&pkgs))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn install_command_lists_exactly_the_missing_packages() {
        let mk = |name, found: bool, pkg| ToolStatus {
            name,
            purpose: "",
            location: found.then(|| PathBuf::from("/x")),
            version: None,
            apt_package: pkg,
        };
        let st = [
            mk("gmsh", true, "gmsh"),
            mk("msh3", false, "libfreefem++"),
            mk("h5py", false, "python3-h5py"),
        ];
        assert_eq!(
            install_command_for_missing(&st).unwrap(),
            "apt-get update && apt-get install -y --no-install-recommends libfreefem++ python3-h5py"
        );
        assert!(install_command_for_missing(&st[..1]).is_none());
    }

    #[test]
    fn unknown_and_missing_tools_are_clear_errors() {
        let e = require("no-such-solver").unwrap_err();
        assert!(e.to_string().contains("no-such-solver"));
        assert!(find_in_path("definitely-not-a-tribo-tool-xyz").is_none());
        assert!(find_in_path("sh").is_some());
    }
}
