//! Scene files: one TOML file describes a whole study — particle, materials,
//! FE backend and accuracy, curve library, tribometer geometry, operating
//! point, integrator, seed, topography resolution — and names the optional
//! physics and outputs it wants in `effects = [...]` (docs/model.md §4: "simulate
//! only the effects a scene calls for").
//!
//! Every key has its default from docs/model.md, so a scene lists only what differs.
//! Unknown keys and unknown effects are errors that name the key (or
//! effect) with its line and column in the file. `scenes/example.toml`
//! documents every key.
//!
//! Two layers: [`Scene`] is the validated, fully defaulted description
//! (with the effects as an [`EffectSet`]); the raw file layer keeps the
//! source spans of the effect strings so that errors can point at them.
//! [`Scene::to_toml_string`] writes a scene back; parsing that text gives
//! the same [`Scene`].

pub mod analytic;
pub mod design;
pub mod design_slurm;
mod effects;
mod library;
mod parse;
pub mod pipeline;
pub mod resolve;
mod schema;
pub mod sphere_fe;
mod stages;
mod validate;

pub use effects::{Effect, EffectSet};
pub use schema::{
    CurvesSpec, DiscMaterial, FeBackend, FeSpec, IntegratorSpec, KindSpec, MaterialsSpec,
    OperatingSpec, ParticleKind, ParticleSpec, Scene, SizeDistributionKind, SizeSpec,
    SpecimenMaterial, TopographySpec, TribometerSpec, DEFAULT_LIBRARY, FE_LEVELS,
};
pub use stages::PAPER_TESTS;

use std::path::PathBuf;

/// Errors reading or validating a scene. Every variant names the file
/// (`origin`) and, where it has one, the line and column (1-based).
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene {path}: {source}")]
    Io {
        /// The scene file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// TOML syntax error, unknown key, or a value of the wrong type.
    #[error("{origin}:{line}:{column}: {message}")]
    Parse {
        /// The scene file (or `<string>`).
        origin: String,
        /// Line, 1-based.
        line: usize,
        /// Column (characters), 1-based.
        column: usize,
        /// What toml reported (for an unknown key: "unknown field `key`, expected …").
        message: String,
    },
    /// An entry of `effects = [...]` that is not a known effect.
    #[error("{origin}:{line}:{column}: unknown effect {name:?}; known effects: {known}")]
    UnknownEffect {
        /// The scene file.
        origin: String,
        /// Line of the offending string, 1-based.
        line: usize,
        /// Column of the offending string (its opening quote), 1-based.
        column: usize,
        /// The offending effect name.
        name: String,
        /// The known effect names, comma separated.
        known: String,
    },
    /// A value that parses but violates a constraint, located in the file.
    #[error("{origin}:{line}:{column}: invalid value of `{key}`: {reason}")]
    InvalidAt {
        /// The scene file.
        origin: String,
        /// Line of the key, 1-based.
        line: usize,
        /// Column of the key, 1-based.
        column: usize,
        /// Dotted key path.
        key: String,
        /// What is wrong and what would be accepted.
        reason: String,
    },
    /// A value that parses but violates a constraint (e.g. a negative load).
    #[error("{origin}: invalid value of `{key}`: {reason}")]
    Invalid {
        /// The scene file.
        origin: String,
        /// Dotted key path, e.g. `operating.f_g_n`.
        key: String,
        /// What is wrong and what would be accepted.
        reason: String,
    },
}

/// Converts a byte offset of `text` into a 1-based (line, column); the
/// column counts characters, not bytes.
pub fn line_col(text: &str, byte_offset: usize) -> (usize, usize) {
    let off = byte_offset.min(text.len());
    let before = &text[..text.floor_char_boundary_compat(off)];
    let line = before.matches('\n').count() + 1;
    let col = match before.rfind('\n') {
        Some(i) => before[i + 1..].chars().count() + 1,
        None => before.chars().count() + 1,
    };
    (line, col)
}

/// `str::floor_char_boundary` is unstable; this is the same for our use.
trait FloorCharBoundary {
    fn floor_char_boundary_compat(&self, i: usize) -> usize;
}

impl FloorCharBoundary for str {
    fn floor_char_boundary_compat(&self, mut i: usize) -> usize {
        while i > 0 && !self.is_char_boundary(i) {
            i -= 1;
        }
        i
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_characters_from_one() {
        let t = "a = 1\nµb = 2\n";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 6), (2, 1));
        // 'b' sits after the two-byte 'µ'.
        assert_eq!(line_col(t, 8), (2, 2));
    }

    #[test]
    fn hardening_without_plasticity_is_rejected() {
        let e = Scene::parse("effects = [\"hardening\"]\n", "t", "t").unwrap_err();
        assert!(e.to_string().contains("plasticity"), "{e}");
    }
}
