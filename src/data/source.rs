//! `ingrid.source` as `render` records it: where a rendered dataset came from and the rig and
//! noise it was rendered with. The key is free-form for other tools, so every field is
//! optional and a field of another type reads as absent; ingrid reads it only through this
//! type (the after-dataset is rendered as the before-dataset was, and new views of another
//! scene or rig are refused).

use serde::{Deserialize, Deserializer, Serialize};

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RenderSource {
    /// `GENERATOR` for datasets that `render` wrote.
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub generator: Option<String>,
    /// The scene's name.
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub scene: Option<String>,
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub scene_file: Option<String>,
    /// Mask noise level in [0, 1].
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub mask_noise: Option<f32>,
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub normal_noise_deg: Option<f32>,
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The rig: horizontal field of view, camera distance from `target`, image size, views.
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub fov_deg: Option<f32>,
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<f32>,
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub size: Option<u32>,
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub train_views: Option<u32>,
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub train_elevation_deg: Option<f32>,
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub eval_views: Option<u32>,
    #[serde(deserialize_with = "lenient", skip_serializing_if = "Option::is_none")]
    pub target: Option<[f32; 3]>,
}

impl RenderSource {
    /// What `render` writes as `generator`.
    pub const GENERATOR: &'static str = "ingrid-gpu render";

    /// The fields of a free-form `ingrid.source` that have the types `render` writes.
    pub fn of(source: &serde_json::Value) -> Self {
        Self::deserialize(source).unwrap_or_default()
    }

    /// Whether `render` wrote it (so that its rig keys are complete).
    pub fn rendered(&self) -> bool {
        self.generator.as_deref() == Some(Self::GENERATOR)
    }
}

/// A field that does not have the expected type reads as absent.
fn lenient<'de, D: Deserializer<'de>, T: serde::de::DeserializeOwned>(
    d: D,
) -> Result<Option<T>, D::Error> {
    let value = serde_json::Value::deserialize(d)?;
    Ok(serde_json::from_value(value).ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_of_other_types_read_as_absent_and_the_rest_as_written() {
        let s = RenderSource::of(&serde_json::json!({
            "generator": "ingrid-gpu render", "scene": 3, "size": 128, "seed": -1,
            "target": [0.0, 0.1], "radius_m": 0.6, "extra": "kept out"
        }));
        assert!(s.rendered());
        assert_eq!(
            (s.scene, s.size, s.seed, s.target),
            (None, Some(128), None, None)
        );
        assert_eq!(s.radius_m, Some(0.6));
        assert_eq!(
            RenderSource::of(&serde_json::json!("free text")),
            RenderSource::default()
        );
    }
}
