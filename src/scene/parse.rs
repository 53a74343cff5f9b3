//! Reading and writing scene text: TOML parsing with source spans for
//! unknown effects, and the round trip back to TOML.

use super::schema::default_seed;
use super::{line_col, Effect, EffectSet, Scene, SceneError};
use super::{
    CurvesSpec, FeSpec, IntegratorSpec, KindSpec, MaterialsSpec, OperatingSpec, ParticleSpec,
    TopographySpec, TribometerSpec,
};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The raw file layer: as [`Scene`] but effects with their source spans.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(default)]
    description: String,
    #[serde(default = "default_seed")]
    seed: u64,
    effects: Vec<toml::Spanned<String>>,
    #[serde(default)]
    inlet_hold_load: crate::dynamics::config::InletHoldLoad,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    particle: Option<ParticleSpec>,
    #[serde(default)]
    materials: MaterialsSpec,
    #[serde(default)]
    fe: FeSpec,
    #[serde(default)]
    curves: CurvesSpec,
    #[serde(default)]
    tribometer: TribometerSpec,
    #[serde(default)]
    operating: OperatingSpec,
    #[serde(default)]
    integrator: IntegratorSpec,
    #[serde(default)]
    topography: TopographySpec,
    #[serde(default)]
    sanity: crate::dynamics::config::SanityLimits,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    particles: Vec<KindSpec>,
}

impl Scene {
    /// Reads and validates a scene file; the name defaults to the file stem.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_owned(),
            source,
        })?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene".into());
        Scene::parse(&text, &path.display().to_string(), &stem)
    }

    /// Parses and validates scene text. `origin` names the text in errors;
    /// `default_name` is used when the scene has no `name`.
    pub fn parse(text: &str, origin: &str, default_name: &str) -> Result<Scene, SceneError> {
        let raw: SceneFile = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map_or((1, 1), |s| line_col(text, s.start));
            SceneError::Parse {
                origin: origin.to_owned(),
                line,
                column,
                message: e.message().trim().to_owned(),
            }
        })?;
        let mut effects = EffectSet::none();
        for s in &raw.effects {
            match Effect::from_name(s.get_ref()) {
                Some(e) => effects.insert(e),
                None => {
                    let (line, column) = line_col(text, s.span().start);
                    return Err(SceneError::UnknownEffect {
                        origin: origin.to_owned(),
                        line,
                        column,
                        name: s.get_ref().clone(),
                        known: Effect::known_names(),
                    });
                }
            }
        }
        if raw.particle.is_some() && !raw.particles.is_empty() {
            return Err(SceneError::Invalid {
                origin: origin.to_owned(),
                key: "particles".into(),
                reason: "a scene has either [particle] (one kind) or [[particles]] (a mixture), \
                         not both; move the [particle] keys into a [[particles]] entry"
                    .into(),
            });
        }
        let scene = Scene {
            name: raw.name.unwrap_or_else(|| default_name.to_owned()),
            description: raw.description,
            seed: raw.seed,
            effects,
            inlet_hold_load: raw.inlet_hold_load,
            particle: raw.particle.unwrap_or_default(),
            particles: raw.particles,
            materials: raw.materials,
            fe: raw.fe,
            curves: raw.curves,
            tribometer: raw.tribometer,
            operating: raw.operating,
            integrator: raw.integrator,
            topography: raw.topography,
            sanity: raw.sanity,
        };
        scene.validate(origin).map_err(|e| match e {
            SceneError::Invalid {
                origin,
                key,
                reason,
            } => match key_position(text, &key) {
                Some((line, column)) => SceneError::InvalidAt {
                    origin,
                    line,
                    column,
                    key,
                    reason,
                },
                None => SceneError::Invalid {
                    origin,
                    key,
                    reason,
                },
            },
            other => other,
        })?;
        Ok(scene)
    }

    /// Writes the scene as TOML (every key, defaults included); parsing
    /// the result gives an equal scene.
    pub fn to_toml_string(&self) -> String {
        let raw = SceneFile {
            name: Some(self.name.clone()),
            description: self.description.clone(),
            seed: self.seed,
            effects: self
                .effects
                .names()
                .into_iter()
                .map(|n| toml::Spanned::new(0..0, n))
                .collect(),
            inlet_hold_load: self.inlet_hold_load,
            particle: self.particles.is_empty().then(|| self.particle.clone()),
            particles: self.particles.clone(),
            materials: self.materials,
            fe: self.fe.clone(),
            curves: self.curves.clone(),
            tribometer: self.tribometer.clone(),
            operating: self.operating.clone(),
            integrator: self.integrator.clone(),
            topography: self.topography.clone(),
            sanity: self.sanity,
        };
        // Serialising plain structs of numbers, strings and arrays cannot fail.
        toml::to_string_pretty(&raw).unwrap_or_else(|e| format!("# serialisation failed: {e}\n"))
    }
}

/// Line and column (1-based) where the dotted `key` (e.g.
/// `operating.f_g_n`, `tribometer.disc_centre_m[0]`) is assigned in scene
/// text: `[table]` headers followed by `name = value` lines, or a dotted
/// `table.name = value` at the top. `None` if the key is not written (a
/// default value).
pub(crate) fn key_position(text: &str, key: &str) -> Option<(usize, usize)> {
    let key = key.split('[').next().unwrap_or(key);
    let mut table = String::new();
    for (ln, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let indent = line.len() - trimmed.len();
        if let Some(rest) = trimmed.strip_prefix('[') {
            if let Some(end) = rest.find(']') {
                table = rest[..end].trim().trim_matches('[').trim().to_owned();
            }
            continue;
        }
        let Some(eq) = trimmed.find('=') else {
            continue;
        };
        let name: String = trimmed[..eq]
            .split('.')
            .map(|p| p.trim().trim_matches('"'))
            .collect::<Vec<_>>()
            .join(".");
        let full = if table.is_empty() {
            name
        } else {
            format!("{table}.{name}")
        };
        if full == key {
            let col = line[..indent].chars().count() + 1;
            return Some((ln + 1, col));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::key_position;

    #[test]
    fn keys_are_located_in_tables_and_dotted_form() {
        let t = "name = \"a\"\n[operating]\n  f_g_n = 3\n[tribometer]\ndisc_centre_m = [0, 1]\n";
        assert_eq!(key_position(t, "operating.f_g_n"), Some((3, 3)));
        assert_eq!(key_position(t, "tribometer.disc_centre_m[1]"), Some((5, 1)));
        assert_eq!(key_position(t, "name"), Some((1, 1)));
        assert_eq!(key_position(t, "operating.travel_m"), None);
        assert_eq!(
            key_position("operating.v_t_m_per_s = 2\n", "operating.v_t_m_per_s"),
            Some((1, 1))
        );
    }
}
