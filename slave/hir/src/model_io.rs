//! The model file: a [`GaussianHmm`] as TOML (default) or JSON (by the `.json` extension).
//!
//! Layout (format `hir-gaussian-hmm/1`): `n_states`, `fan_half_angle_rad`, `pi`, `transitions`
//! (rows sum to 1, `transitions[i][j] = P(j | i)`), an optional `[training]` table
//! ([`TrainingInfo`]), an optional `[features]` table ([`FeatureOptions`]: the pipeline the
//! observations come from; absent: raw forces with the default deadband), an optional `comment`, and one `[[states]]` table per state in sector order
//! with `sector`, `sector_angle_rad`, `sector_angle_deg` (informative), `mean_n = [f1, f2]` and
//! `covariance_n2 = [[xx, xy], [xy, yy]]`. TOML files may start with `#` comment lines (the training
//! command is written there). Loading validates everything and names the offending field.

use std::path::Path;

use nalgebra::Matrix2;
use serde::{Deserialize, Serialize};

use super::features::FeatureOptions;
use super::hmm::{GaussianHmm, TrainingInfo};
use super::sectors::force_angle_rad;
use super::HirError;

/// Format tag written to and required in model files.
pub const MODEL_FORMAT: &str = "hir-gaussian-hmm/1";

/// The shipped model, `models/hir_default.toml` of the workspace, embedded at build time (BIC
/// chose N = 8 on generated data; how it was made is in `slave/hir/README.md`): the default of
/// every binary that takes a `--hir-model`, so no binary depends on where it was built.
pub const SHIPPED_MODEL_TOML: &str = include_str!("../../../models/hir_default.toml");

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    format: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    comment: Option<String>,
    n_states: usize,
    fan_half_angle_rad: f64,
    pi: Vec<f64>,
    transitions: Vec<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    training: Option<TrainingInfo>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    features: Option<FeatureOptions>,
    states: Vec<StateFile>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StateFile {
    sector: usize,
    sector_angle_rad: f64,
    #[serde(default)]
    sector_angle_deg: f64,
    mean_n: [f64; 2],
    covariance_n2: [[f64; 2]; 2],
}

fn is_json(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

impl GaussianHmm {
    /// Loads and validates a model file (TOML, or JSON when the name ends in `.json`).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, HirError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|error| HirError::Io {
            path: path.into(),
            error,
        })?;
        Self::from_model_text(&text, is_json(path)).map_err(|e| match e {
            HirError::ModelParse { reason, .. } => HirError::ModelParse {
                path: path.into(),
                reason,
            },
            other => HirError::ModelFile {
                path: path.into(),
                error: Box::new(other),
            },
        })
    }

    /// The shipped model ([`SHIPPED_MODEL_TOML`]).
    pub fn shipped() -> Result<Self, HirError> {
        Self::from_model_text(SHIPPED_MODEL_TOML, false)
    }

    /// The model file at `path`, or the shipped model when `path` is `None`.
    pub fn load_or_shipped(path: Option<&Path>) -> Result<Self, HirError> {
        match path {
            Some(p) => Self::load(p),
            None => Self::shipped(),
        }
    }

    /// Parses a model from text (`json = false` for TOML). Parse errors carry an empty path.
    pub fn from_model_text(text: &str, json: bool) -> Result<Self, HirError> {
        let parse_err = |reason: String| HirError::ModelParse {
            path: Default::default(),
            reason,
        };
        let file: ModelFile = if json {
            serde_json::from_str(text).map_err(|e| parse_err(e.to_string()))?
        } else {
            toml::from_str(text).map_err(|e| parse_err(e.to_string()))?
        };
        let invalid = |field: String, reason: String| HirError::InvalidModel { field, reason };
        if file.format != MODEL_FORMAT {
            return Err(invalid(
                "format".into(),
                format!("is {:?}, expected {MODEL_FORMAT:?}", file.format),
            ));
        }
        if file.states.len() != file.n_states {
            return Err(invalid(
                "states".into(),
                format!(
                    "has {} entries, n_states is {}",
                    file.states.len(),
                    file.n_states
                ),
            ));
        }
        let mut prev_angle = f64::NEG_INFINITY;
        for (k, s) in file.states.iter().enumerate() {
            if s.sector != k {
                return Err(invalid(
                    format!("states[{k}].sector"),
                    format!("is {}, expected {k}", s.sector),
                ));
            }
            let a = force_angle_rad(s.mean_n);
            if a < prev_angle {
                return Err(invalid(
                    format!("states[{k}].mean_n"),
                    format!(
                        "angle {:.3} deg is right of state {}: states must be in sector order",
                        a.to_degrees(),
                        k - 1
                    ),
                ));
            }
            prev_angle = a;
        }
        let means = file.states.iter().map(|s| s.mean_n).collect();
        let covs = file
            .states
            .iter()
            .map(|s| {
                let c = s.covariance_n2;
                Matrix2::new(c[0][0], c[0][1], c[1][0], c[1][1])
            })
            .collect();
        let model = GaussianHmm::new(
            file.pi,
            file.transitions,
            means,
            covs,
            file.fan_half_angle_rad,
        )?;
        let model = match file.features {
            Some(f) => {
                f.validate()
                    .map_err(|e| invalid("features".into(), e.to_string()))?;
                model.with_features(f)
            }
            None => model,
        };
        Ok(match file.training {
            Some(t) => model.with_training(t),
            None => model,
        })
    }

    /// Serialises the model (TOML or JSON), with an optional comment (TOML: `#` header lines).
    pub fn to_model_text(&self, json: bool, comment: Option<&str>) -> Result<String, HirError> {
        let file = ModelFile {
            format: MODEL_FORMAT.into(),
            comment: if json {
                comment.map(str::to_string)
            } else {
                None
            },
            n_states: self.n_states(),
            fan_half_angle_rad: self.fan_half_angle_rad(),
            pi: self.pi().to_vec(),
            transitions: self.transitions(),
            training: self.training().cloned(),
            features: Some(*self.features()),
            states: self
                .states()
                .iter()
                .enumerate()
                .map(|(k, s)| {
                    let c = s.emission.covariance_n2();
                    StateFile {
                        sector: k,
                        sector_angle_rad: s.sector_angle_rad,
                        sector_angle_deg: s.sector_angle_rad.to_degrees(),
                        mean_n: s.emission.mean_n(),
                        covariance_n2: [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]],
                    }
                })
                .collect(),
        };
        let ser_err = |reason: String| HirError::ModelSerialise {
            path: Default::default(),
            reason,
        };
        if json {
            let mut s = serde_json::to_string_pretty(&file).map_err(|e| ser_err(e.to_string()))?;
            s.push('\n');
            Ok(s)
        } else {
            let body = toml::to_string(&file).map_err(|e| ser_err(e.to_string()))?;
            let header: String = comment
                .map(|c| c.lines().map(|l| format!("# {l}\n")).collect::<String>() + "\n")
                .unwrap_or_default();
            Ok(header + &body)
        }
    }

    /// Writes the model file (TOML, or JSON when the name ends in `.json`).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), HirError> {
        self.save_with_comment(path, None)
    }

    /// [`GaussianHmm::save`] with a comment (e.g. the command that produced the model).
    pub fn save_with_comment(
        &self,
        path: impl AsRef<Path>,
        comment: Option<&str>,
    ) -> Result<(), HirError> {
        let path = path.as_ref();
        let text = self
            .to_model_text(is_json(path), comment)
            .map_err(|e| match e {
                HirError::ModelSerialise { reason, .. } => HirError::ModelSerialise {
                    path: path.into(),
                    reason,
                },
                other => other,
            })?;
        std::fs::write(path, text).map_err(|error| HirError::Io {
            path: path.into(),
            error,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_model_is_the_workspace_file() {
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/hir_default.toml");
        let shipped = GaussianHmm::shipped().unwrap();
        assert_eq!(shipped, GaussianHmm::load(file).unwrap());
        assert_eq!(shipped.n_states(), 8);
        assert_eq!(GaussianHmm::load_or_shipped(None).unwrap(), shipped);
    }
}
