//! Mesh conversion gmsh `.msh` → XDMF through Python's `meshio`, driven
//! from Rust with pyo3 (cargo feature `meshio`, on by default).
//!
//! dolfinx 0.5.2 reads its mesh from XDMF, and this machine has no gmsh
//! Python module, so the route is: gmsh CLI → `.msh` → meshio (here) →
//! XDMF with tetrahedra only → `XDMFFile.read_mesh(name="Grid")` in the
//! deck. meshio is driven in-process through the embedded interpreter that
//! pyo3 links (`PYO3_PYTHON=/usr/bin/python3`, set in `.cargo/config.toml`;
//! Debian's meshio has no command-line entry point).
//!
//! What the conversion does, besides copying: it keeps only the `tetra`
//! cell block (surface triangles, edges and points of the gmsh file are
//! dropped; the deck finds the base and top faces geometrically), removes
//! nodes that no tetrahedron uses (gmsh keeps geometry points; dolfinx
//! needs every node in a cell), renumbers the cells accordingly, and
//! reports the mesh's size, bounding box and volume in [`MeshInfo`] so that
//! a caller can check the mesh against the block it asked for.
//!
//! A missing libpython fails when the program loads (before `main`); a
//! missing `meshio` or `h5py` module (meshio's XDMF writer needs h5py even
//! for XML data) is reported as [`MeshioError::MissingModule`], naming the
//! Debian packages to install.

use pyo3::prelude::*;
use std::path::{Path, PathBuf};

/// The Debian command that installs everything this module needs.
pub const INSTALL_HINT: &str =
    "apt-get install -y --no-install-recommends python3-meshio python3-h5py";

/// Errors of the mesh conversion. Each names the file or module and what to do.
#[derive(Debug, thiserror::Error)]
pub enum MeshioError {
    /// A Python module the conversion needs cannot be imported.
    #[error("Python module `{module}` is not available to the embedded /usr/bin/python3 ({message}); install it with: {install}")]
    MissingModule {
        /// The module (`meshio`, `h5py`, `numpy`).
        module: String,
        /// Python's message.
        message: String,
        /// The command that installs it.
        install: &'static str,
    },
    /// meshio could not read the input file.
    #[error("meshio cannot read {path}: {message} (is it a gmsh .msh file? run gmsh first)")]
    Read {
        /// The input file.
        path: PathBuf,
        /// Python's message.
        message: String,
    },
    /// The input has no tetrahedra (a 2-D mesh, or gmsh ran without `-3`).
    #[error(
        "{path} holds no tetrahedra (cell blocks found: {found:?}); mesh the volume with `gmsh -3`"
    )]
    NoTetrahedra {
        /// The input file.
        path: PathBuf,
        /// Cell types present in the file.
        found: Vec<String>,
    },
    /// The tetrahedra reference a node index that the file does not hold.
    #[error(
        "{path}: tetrahedron {cell} references node {node}, but the file holds {n_points} nodes"
    )]
    BadConnectivity {
        /// The input file.
        path: PathBuf,
        /// Index of the offending tetrahedron.
        cell: usize,
        /// The node index it references.
        node: i64,
        /// Number of nodes in the file.
        n_points: usize,
    },
    /// meshio could not write the XDMF file (or its HDF5 companion).
    #[error("meshio cannot write {path}: {message}")]
    Write {
        /// The output file.
        path: PathBuf,
        /// Python's message.
        message: String,
    },
    /// Any other Python failure during the conversion.
    #[error("Python failed while {context}: {message}")]
    Python {
        /// What was being done.
        context: &'static str,
        /// Python's message.
        message: String,
    },
}

/// What the converted mesh holds. Lengths are in the units of the input
/// file (the block meshes of tribo are written in mm).
#[derive(Debug, Clone, PartialEq)]
pub struct MeshInfo {
    /// Nodes written (those used by at least one tetrahedron).
    pub n_points: usize,
    /// Tetrahedra written.
    pub n_tetrahedra: usize,
    /// Nodes of the input that no tetrahedron uses (dropped).
    pub n_points_dropped: usize,
    /// Cell blocks of the input other than `tetra` (type, number of cells), dropped.
    pub dropped_cells: Vec<(String, usize)>,
    /// Smallest coordinates of the written nodes, file units.
    pub bbox_min: [f64; 3],
    /// Largest coordinates of the written nodes, file units.
    pub bbox_max: [f64; 3],
    /// Sum of the tetrahedra's volumes, file units³.
    pub volume: f64,
    /// Tetrahedra with negative orientation (allowed; dolfinx reorders).
    pub n_inverted: usize,
    /// Smallest |volume| of a tetrahedron, file units³ (0 means a degenerate cell).
    pub min_tet_volume: f64,
}

/// Imports a Python module, turning failure into [`MeshioError::MissingModule`].
fn import_required<'py>(
    py: Python<'py>,
    module: &str,
) -> Result<Bound<'py, PyModule>, MeshioError> {
    py.import(module).map_err(|e| MeshioError::MissingModule {
        module: module.to_owned(),
        message: e.to_string(),
        install: INSTALL_HINT,
    })
}

/// Checks that `meshio` and `h5py` can be imported by the embedded Python
/// (what [`msh_to_xdmf`] needs), e.g. before preparing many jobs.
pub fn check_available() -> Result<(), MeshioError> {
    Python::attach(|py| {
        import_required(py, "meshio")?;
        import_required(py, "h5py")?;
        Ok(())
    })
}

/// Signed volume of the tetrahedron (a, b, c, d): (b−a)·((c−a)×(d−a))/6.
fn tet_volume_signed(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> f64 {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let w = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
    (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
        + u[2] * (v[0] * w[1] - v[1] * w[0]))
        / 6.0
}

/// Converts the gmsh mesh `msh` into an XDMF file `xdmf` (plus its HDF5
/// companion with the same stem) holding only the tetrahedra and the nodes
/// they use, for `dolfinx.io.XDMFFile(...).read_mesh(name="Grid")`.
///
/// Errors: [`MeshioError::MissingModule`] when meshio/h5py are not
/// installed (with the install command), [`MeshioError::Read`] /
/// [`MeshioError::Write`] for file problems, [`MeshioError::NoTetrahedra`]
/// for a mesh without volume cells.
pub fn msh_to_xdmf(msh: &Path, xdmf: &Path) -> Result<MeshInfo, MeshioError> {
    Python::attach(|py| {
        let meshio = import_required(py, "meshio")?;
        import_required(py, "h5py")?;
        let numpy = import_required(py, "numpy")?;
        let pyerr = |context: &'static str| {
            move |e: PyErr| MeshioError::Python {
                context,
                message: e.to_string(),
            }
        };

        let m = meshio
            .call_method1("read", (msh.to_string_lossy().into_owned(),))
            .map_err(|e| MeshioError::Read {
                path: msh.to_owned(),
                message: e.to_string(),
            })?;
        let points: Vec<[f64; 3]> = m
            .getattr("points")
            .and_then(|p| p.call_method0("tolist"))
            .and_then(|p| p.extract())
            .map_err(pyerr("reading the node coordinates"))?;

        let mut tets: Vec<[i64; 4]> = Vec::new();
        let mut dropped_cells = Vec::new();
        let mut found = Vec::new();
        let blocks = m
            .getattr("cells")
            .map_err(pyerr("reading the cell blocks"))?;
        for block in blocks
            .try_iter()
            .map_err(pyerr("iterating the cell blocks"))?
        {
            let block = block.map_err(pyerr("iterating the cell blocks"))?;
            let kind: String = block
                .getattr("type")
                .and_then(|t| t.extract())
                .map_err(pyerr("reading a cell block's type"))?;
            let data = block.getattr("data").map_err(pyerr("reading cell data"))?;
            if kind == "tetra" {
                let mut cells: Vec<[i64; 4]> = data
                    .call_method0("tolist")
                    .and_then(|d| d.extract())
                    .map_err(pyerr("reading the tetrahedra"))?;
                tets.append(&mut cells);
            } else {
                let n: usize = data.len().map_err(pyerr("counting cells"))?;
                dropped_cells.push((kind.clone(), n));
            }
            found.push(kind);
        }
        if tets.is_empty() {
            return Err(MeshioError::NoTetrahedra {
                path: msh.to_owned(),
                found,
            });
        }

        // keep only the nodes the tetrahedra use, renumbered in their original order
        let mut new_index = vec![-1i64; points.len()];
        for (ci, t) in tets.iter().enumerate() {
            for &n in t {
                if n < 0 || n as usize >= points.len() {
                    return Err(MeshioError::BadConnectivity {
                        path: msh.to_owned(),
                        cell: ci,
                        node: n,
                        n_points: points.len(),
                    });
                }
                new_index[n as usize] = 0;
            }
        }
        let mut kept: Vec<[f64; 3]> = Vec::with_capacity(points.len());
        for (i, slot) in new_index.iter_mut().enumerate() {
            if *slot == 0 {
                *slot = kept.len() as i64;
                kept.push(points[i]);
            }
        }
        for t in tets.iter_mut() {
            for n in t.iter_mut() {
                *n = new_index[*n as usize];
            }
        }

        let mut bbox_min = [f64::INFINITY; 3];
        let mut bbox_max = [f64::NEG_INFINITY; 3];
        for p in &kept {
            for k in 0..3 {
                bbox_min[k] = bbox_min[k].min(p[k]);
                bbox_max[k] = bbox_max[k].max(p[k]);
            }
        }
        let (mut volume, mut n_inverted, mut min_tet_volume) = (0.0, 0usize, f64::INFINITY);
        for t in &tets {
            let v = tet_volume_signed(
                kept[t[0] as usize],
                kept[t[1] as usize],
                kept[t[2] as usize],
                kept[t[3] as usize],
            );
            if v < 0.0 {
                n_inverted += 1;
            }
            volume += v.abs();
            min_tet_volume = min_tet_volume.min(v.abs());
        }

        let pts_arr = numpy
            .call_method1("array", (kept.clone(),))
            .map_err(pyerr("building the node array"))?;
        let tet_arr = numpy
            .call_method1("array", (tets.clone(),))
            .map_err(pyerr("building the tetrahedron array"))?;
        let out = meshio
            .call_method1("Mesh", (pts_arr, vec![("tetra", tet_arr)]))
            .map_err(pyerr("building the output mesh"))?;
        meshio
            .call_method1("write", (xdmf.to_string_lossy().into_owned(), out))
            .map_err(|e| MeshioError::Write {
                path: xdmf.to_owned(),
                message: e.to_string(),
            })?;

        Ok(MeshInfo {
            n_points: kept.len(),
            n_tetrahedra: tets.len(),
            n_points_dropped: points.len() - kept.len(),
            dropped_cells,
            bbox_min,
            bbox_max,
            volume,
            n_inverted,
            min_tet_volume,
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_tetrahedron_volume_is_one_sixth_and_orientation_flips_its_sign() {
        let (a, b, c, d) = ([0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
        assert!((tet_volume_signed(a, b, c, d) - 1.0 / 6.0).abs() < 1e-15);
        assert!((tet_volume_signed(a, c, b, d) + 1.0 / 6.0).abs() < 1e-15);
    }

    #[test]
    fn a_missing_module_names_the_install_command() {
        let err = Python::attach(|py| import_required(py, "tribo_no_such_module_xyz").unwrap_err());
        let text = err.to_string();
        assert!(text.contains("tribo_no_such_module_xyz"), "{text}");
        assert!(text.contains(INSTALL_HINT), "{text}");
    }
}
