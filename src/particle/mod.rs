//! Particle model input (docs/model.md §1.1): a rigid closed triangle mesh in its
//! body frame (STL or OBJ, coordinates in metres), validated and centred on
//! its volume centroid; the built-in example particle; the particle height
//! h_p(r); the support orientations ([`support`]); and the lower-surface
//! height field that the FE stage presses into a block
//! ([`lower_surface_height_field`]).

pub mod convex;
pub mod example;
mod heightfield;
pub mod io;
mod mesh;
pub mod plot;
pub mod sanity;
pub mod shapes;
pub mod size;
pub mod support;

pub use heightfield::{
    lower_surface_height_field, lower_surface_height_field_with, lower_surface_planes, posed_frame,
    PosedFrame, LARGE_MESH_TRIANGLES, MAX_HULL_PLANES,
};
pub use mesh::PLAUSIBLE_SIZE_M;

use nalgebra::{Point3, Vector3};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a particle mesh cannot be used. Every variant names the file.
#[derive(Debug, Error)]
pub enum ParticleError {
    /// The file cannot be read.
    #[error("cannot read particle mesh {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is empty or contains no triangles.
    #[error("particle mesh {path} is empty (no triangles)")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The extension is neither .stl nor .obj.
    #[error("particle mesh {path}: unknown format (expected a .stl or .obj file)")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// The content does not parse.
    #[error("particle mesh {path} does not parse: {fault}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What and where.
        fault: String,
    },
    /// A coordinate is NaN or infinite.
    #[error("particle mesh {path}: triangle {triangle} has a NaN or infinite coordinate")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// Triangle index (0-based, in file order).
        triangle: usize,
    },
    /// A triangle has (near) zero area.
    #[error(
        "particle mesh {path}: triangle {triangle} is degenerate (area {area_m2:e} m², corners \
         {corners:?}); remove zero-area triangles"
    )]
    Degenerate {
        /// The file.
        path: PathBuf,
        /// Triangle index (0-based, after welding, in file order).
        triangle: usize,
        /// Its area, m².
        area_m2: f64,
        /// Its corners, m.
        corners: [[f64; 3]; 3],
    },
    /// An edge is not shared by exactly two triangles: the mesh has holes
    /// or non-manifold edges.
    #[error(
        "particle mesh {path} is not a closed 2-manifold: edge {a:?}–{b:?} is used by {uses} \
         triangle(s) (must be 2; {n_bad_edges} such edge(s) in all); close the holes"
    )]
    NotManifold {
        /// The file.
        path: PathBuf,
        /// How many triangles use the edge.
        uses: usize,
        /// Edge end point, m.
        a: [f64; 3],
        /// Edge end point, m.
        b: [f64; 3],
        /// Number of offending edges.
        n_bad_edges: usize,
    },
    /// Two triangles sharing an edge are oriented inconsistently.
    #[error(
        "particle mesh {path}: the triangles at edge {a:?}–{b:?} are oriented inconsistently \
         (both traverse it in the same direction); fix the winding"
    )]
    NotOriented {
        /// The file.
        path: PathBuf,
        /// Edge end point, m.
        a: [f64; 3],
        /// Edge end point, m.
        b: [f64; 3],
    },
    /// The enclosed volume is zero (flat or self-cancelling surface).
    #[error("particle mesh {path} encloses zero volume ({volume_m3:e} m³)")]
    ZeroVolume {
        /// The file.
        path: PathBuf,
        /// Signed volume, m³.
        volume_m3: f64,
    },
    /// The unit scale (metres per file unit) is zero, negative, NaN or huge.
    #[error(
        "particle mesh {path}: the unit scale {value} m per file unit is outside the allowed \
         range {range} (use 1 for a file in metres, 1e-3 for millimetres)"
    )]
    InvalidScale {
        /// The file.
        path: PathBuf,
        /// The scale given.
        value: f64,
        /// The allowed range.
        range: String,
    },
    /// The particle's size is outside [`PLAUSIBLE_SIZE_M`]: almost always a
    /// file in mm or µm read as metres.
    #[error(
        "particle mesh {path}: size {size_m:.4e} m is outside the plausible 10 µm – 10 cm{hint}; \
         refusing to size FE jobs from it"
    )]
    ImplausibleSize {
        /// The file.
        path: PathBuf,
        /// Largest extent of the bounding box, m.
        size_m: f64,
        /// What to do (the unit the size suggests).
        hint: String,
    },
    /// The mesh has several bodies or is strongly non-convex, while the
    /// model uses its convex hull.
    #[error(
        "particle mesh {path} is not one convex body: {what}; tribo models one rigid grain \
         through its convex hull: split the file into one grain per file, or pass {flag} to \
         use the convex hull"
    )]
    NotOneConvexBody {
        /// The file.
        path: PathBuf,
        /// What differs (volumes, body count).
        what: String,
        /// The option that selects the hull.
        flag: String,
    },
    /// The convex hull of the vertices could not be built.
    #[error("particle mesh {path}: convex hull failed: {source}")]
    Hull {
        /// The file.
        path: PathBuf,
        /// The hull error.
        source: crate::orient::HullError,
    },
}

/// A rigid particle: a closed, outward-oriented triangle mesh in its body
/// frame with its volume centroid at the origin, m.
#[derive(Debug, Clone, PartialEq)]
pub struct Particle {
    /// File stem, or "example" for the built-in particle.
    pub name: String,
    /// Vertices, body frame, centroid at the origin, m.
    pub vertices_body_m: Vec<Point3<f64>>,
    /// Triangles (indices into `vertices_body_m`), outward-oriented.
    pub triangles: Vec<[u32; 3]>,
    /// SHA-256 (hex) of the vertex coordinates (f64 little-endian) followed
    /// by the triangle indices (u32 little-endian).
    pub hash: String,
}

impl Particle {
    /// Reads an STL (ASCII or binary) or OBJ file with coordinates in
    /// metres, welds, validates and centres it. Returns the particle and
    /// warnings (units hint, flipped orientation).
    pub fn load(path: &Path) -> Result<(Particle, Vec<String>), ParticleError> {
        Self::load_scaled(path, 1.0)
    }

    /// Like [`Particle::load`], with the file's coordinates multiplied by
    /// `scale_m_per_unit` (1e-3 for a file in mm).
    pub fn load_scaled(
        path: &Path,
        scale_m_per_unit: f64,
    ) -> Result<(Particle, Vec<String>), ParticleError> {
        if !crate::ranges::SCALE_M_PER_UNIT.contains(scale_m_per_unit) {
            return Err(ParticleError::InvalidScale {
                path: path.to_path_buf(),
                value: scale_m_per_unit,
                range: crate::ranges::SCALE_M_PER_UNIT.to_string(),
            });
        }
        let format = io::Format::from_path(path).ok_or_else(|| ParticleError::UnknownFormat {
            path: path.to_path_buf(),
        })?;
        let bytes = std::fs::read(path).map_err(|source| ParticleError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "particle".to_string());
        Self::from_bytes(&name, path, &bytes, format, scale_m_per_unit)
    }

    fn from_bytes(
        name: &str,
        path: &Path,
        bytes: &[u8],
        format: io::Format,
        scale_m_per_unit: f64,
    ) -> Result<(Particle, Vec<String>), ParticleError> {
        let mut soup = io::read_mesh_bytes(path, bytes, format)?;
        if scale_m_per_unit != 1.0 {
            for t in soup.iter_mut() {
                for p in t.iter_mut() {
                    *p = Point3::from(p.coords * scale_m_per_unit);
                }
            }
        }
        let (v, t) = mesh::weld(path, &soup)?;
        Self::from_indexed(name, path, v, t)
    }

    /// Parses mesh bytes as if read from `path` (whose extension picks the
    /// format); never panics. For tests and embedded meshes.
    pub fn from_file_bytes(
        path: &Path,
        bytes: &[u8],
    ) -> Result<(Particle, Vec<String>), ParticleError> {
        let format = io::Format::from_path(path).ok_or_else(|| ParticleError::UnknownFormat {
            path: path.to_path_buf(),
        })?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "particle".to_string());
        Self::from_bytes(&name, path, bytes, format, 1.0)
    }

    /// Validates an indexed mesh (m) given in memory; `source` names it in
    /// errors. The mesh is centred on its volume centroid.
    pub fn from_indexed(
        name: &str,
        source: &Path,
        vertices_m: Vec<Point3<f64>>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<(Particle, Vec<String>), ParticleError> {
        let c = mesh::validate(source, vertices_m, triangles)?;
        let hash = hash_mesh(&c.vertices, &c.triangles);
        Ok((
            Particle {
                name: name.to_string(),
                vertices_body_m: c.vertices,
                triangles: c.triangles,
                hash,
            },
            c.warnings,
        ))
    }

    /// The built-in example particle (docs/model.md §1.1): `meshes/example-particle.stl`
    /// embedded at compile time (see [`example`] for how it is generated;
    /// `tribo particle --write-example PATH` reproduces it). Smallest width
    /// 2.12 mm, largest 4.90 mm.
    pub fn builtin_example() -> Particle {
        const STL: &[u8] = include_bytes!("../../meshes/example-particle.stl");
        let (mut p, _) = Self::from_file_bytes(Path::new(example::EXAMPLE_STL_PATH), STL)
            .expect("the embedded example mesh is valid (checked by tests)");
        p.name = "example".to_string();
        p
    }

    /// Particle height `h_p(r) = max_v (v·r) − min_v (v·r)` (docs/model.md §1.1), m:
    /// the width along `r` (unit, body frame). Brute force over the
    /// vertices; use [`convex::ConvexSupport`] for many queries.
    pub fn height_m(&self, r_body: &Vector3<f64>) -> f64 {
        let (lo, hi) = self.support_extent_m(r_body);
        hi - lo
    }

    /// `(min_v v·r, max_v v·r)` over the vertices, m.
    pub fn support_extent_m(&self, r_body: &Vector3<f64>) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for v in &self.vertices_body_m {
            let d = v.coords.dot(r_body);
            lo = lo.min(d);
            hi = hi.max(d);
        }
        (lo, hi)
    }

    /// Largest extent of the axis-aligned bounding box (body frame), m.
    pub fn size_m(&self) -> f64 {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for v in &self.vertices_body_m {
            lo = lo.inf(&v.coords);
            hi = hi.sup(&v.coords);
        }
        (hi - lo).max()
    }

    /// Refuses a particle whose size is outside [`PLAUSIBLE_SIZE_M`]; the
    /// stages that size meshes and grids from h_p (FE jobs, topography)
    /// would otherwise allocate for a particle 1000× too large or small.
    /// `units_flag` names the option that sets the unit (e.g. "--units").
    pub fn check_plausible_size(&self, path: &Path, units_flag: &str) -> Result<(), ParticleError> {
        let size = self.size_m();
        if size >= PLAUSIBLE_SIZE_M.0 && size <= PLAUSIBLE_SIZE_M.1 {
            return Ok(());
        }
        let hint = if size > PLAUSIBLE_SIZE_M.1 && size < 1000.0 {
            format!(" (coordinates in mm? pass {units_flag} mm)")
        } else if size >= 1000.0 {
            format!(" (coordinates in µm? pass {units_flag} um)")
        } else {
            format!(" (coordinates too small: check {units_flag})")
        };
        Err(ParticleError::ImplausibleSize {
            path: path.to_path_buf(),
            size_m: size,
            hint,
        })
    }

    /// Enclosed volume, m³.
    pub fn volume_m3(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices_body_m[i as usize].coords);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// Volume centroid, m (the origin after loading, up to round-off).
    pub fn centroid_m(&self) -> Point3<f64> {
        let mut vol = 0.0;
        let mut m = Vector3::zeros();
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.vertices_body_m[i as usize].coords);
            let v6 = a.dot(&b.cross(&c));
            vol += v6;
            m += (a + b + c) * v6;
        }
        Point3::from(m / (4.0 * vol))
    }

    /// The particle's convex hull as a fast support-query structure.
    pub fn convex_support(&self) -> Result<convex::ConvexSupport, ParticleError> {
        convex::ConvexSupport::new(&self.vertices_body_m).map_err(|source| ParticleError::Hull {
            path: PathBuf::from(&self.name),
            source,
        })
    }
}

/// SHA-256 (hex) of vertex coordinates (f64 LE) then triangle indices (u32 LE).
pub fn hash_mesh(vertices: &[Point3<f64>], triangles: &[[u32; 3]]) -> String {
    let mut bytes = Vec::with_capacity(vertices.len() * 24 + triangles.len() * 12);
    for v in vertices {
        for x in [v.x, v.y, v.z] {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    for t in triangles {
        for i in t {
            bytes.extend_from_slice(&i.to_le_bytes());
        }
    }
    crate::util::sha256_hex(&bytes)
}
