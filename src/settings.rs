//! `--set KEY=VALUE` overrides for any settings struct: keys are the struct's JSON field
//! names, dotted for nested structs (`w_consistency=0.05`, `features.margin=0.5`).

use serde::Serialize;
use serde::de::DeserializeOwned;

/// `settings` with `overrides` applied; the error names the offending item and lists the keys.
pub fn with_overrides<T: Serialize + DeserializeOwned>(
    settings: &T,
    overrides: &[String],
) -> Result<T, String> {
    let mut json = serde_json::to_value(settings).map_err(|e| e.to_string())?;
    for item in overrides {
        let (key, value) = item
            .split_once('=')
            .ok_or_else(|| format!("--set {item}: expected KEY=VALUE"))?;
        let mut slot = &mut json;
        for part in key.split('.') {
            slot = slot.get_mut(part).ok_or_else(|| {
                format!(
                    "--set {item}: no setting `{key}`; the settings are: {}",
                    serde_json::to_string(settings).unwrap_or_default()
                )
            })?;
        }
        *slot = serde_json::from_str(value).map_err(|e| format!("--set {item}: {e}"))?;
    }
    serde_json::from_value(json).map_err(|e| format!("--set: {e}"))
}
