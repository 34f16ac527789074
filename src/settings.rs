//! `--set KEY=VALUE` overrides for any settings struct: keys are the struct's JSON field
//! names, dotted for nested structs (`w_consistency=0.05`, `features.margin=0.5`).

use serde::Serialize;
use serde::de::DeserializeOwned;

/// An override that cannot be applied, naming the item as it was given.
#[derive(Debug, thiserror::Error)]
pub enum OverrideError {
    #[error("--set {item}: expected KEY=VALUE")]
    NotKeyValue { item: String },
    /// `known` is every setting with its current value, as JSON.
    #[error("--set {item}: no setting `{key}`; the settings are: {known}")]
    UnknownKey {
        item: String,
        key: String,
        known: String,
    },
    #[error("--set {item}: {message}")]
    BadValue { item: String, message: String },
    /// The settings with every override applied do not form valid settings.
    #[error("--set: {0}")]
    Invalid(String),
}

/// `settings` with `overrides` applied; the error names the offending item and lists the keys.
pub fn with_overrides<T: Serialize + DeserializeOwned>(
    settings: &T,
    overrides: &[String],
) -> Result<T, OverrideError> {
    let invalid = |e: serde_json::Error| OverrideError::Invalid(e.to_string());
    let mut json = serde_json::to_value(settings).map_err(invalid)?;
    for item in overrides {
        let (key, value) = item
            .split_once('=')
            .ok_or_else(|| OverrideError::NotKeyValue { item: item.clone() })?;
        let mut slot = &mut json;
        for part in key.split('.') {
            slot = slot
                .get_mut(part)
                .ok_or_else(|| OverrideError::UnknownKey {
                    item: item.clone(),
                    key: key.into(),
                    known: serde_json::to_string(settings).unwrap_or_default(),
                })?;
        }
        *slot = serde_json::from_str(value).map_err(|e| OverrideError::BadValue {
            item: item.clone(),
            message: e.to_string(),
        })?;
    }
    serde_json::from_value(json).map_err(invalid)
}
