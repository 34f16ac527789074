//! `RUN/visibility.safetensors`: `visibility` F32 [nz, ny, nx] (-1 off the objects) with the
//! grid in `__metadata__` (`origin`, `voxel_size`, `dims`, as in field.safetensors).

use std::path::Path;

use serde_json::json;

use super::VisibilityField;
use crate::field::grid::GridParams;
use crate::field::io::{FieldFileError, SafeTensors, write_tensors};

pub type VisibilityFileError = FieldFileError;

pub fn save_visibility(path: &Path, field: &VisibilityField) -> Result<(), FieldFileError> {
    let g = &field.grid;
    let [nx, ny, nz] = g.dims;
    let bytes = field.values.iter().flat_map(|v| v.to_le_bytes()).collect();
    let tensors = [(
        "visibility",
        "F32",
        vec![nz as usize, ny as usize, nx as usize],
        bytes,
    )];
    let metadata = json!({
        "format": "ingrid visibility v1",
        "origin": serde_json::to_string(&g.origin).unwrap_or_default(),
        "voxel_size": g.voxel_size.to_string(),
        "dims": serde_json::to_string(&g.dims).unwrap_or_default(),
    });
    write_tensors(path, &tensors, metadata)
}

pub fn load_visibility(path: &Path) -> Result<VisibilityField, FieldFileError> {
    let file = SafeTensors::read(path)?;
    let parse = |key: &str| -> Result<serde_json::Value, FieldFileError> {
        file.metadata(key)
            .and_then(|t| serde_json::from_str(t).ok())
            .ok_or_else(|| file.error(&format!("__metadata__.{key}"), "missing or malformed"))
    };
    let bad = |key: &str| file.error(&format!("__metadata__.{key}"), "malformed");
    let origin: [f32; 3] = serde_json::from_value(parse("origin")?).map_err(|_| bad("origin"))?;
    let dims: [u32; 3] = serde_json::from_value(parse("dims")?).map_err(|_| bad("dims"))?;
    let voxel_size = parse("voxel_size")?
        .as_f64()
        .ok_or_else(|| bad("voxel_size"))? as f32;
    let grid = GridParams {
        origin,
        voxel_size,
        dims,
        _pad: 0,
    };
    if let Some((key, message)) = grid.problem() {
        return Err(file.error(&format!("__metadata__.{key}"), message));
    }
    let values = file.f32s("visibility", grid.voxel_count())?;
    if values
        .iter()
        .any(|v| !v.is_finite() || *v > 1.0 || (*v < 0.0 && *v != -1.0))
    {
        return Err(file.error("visibility", "values must be -1 or lie in [0, 1]"));
    }
    Ok(VisibilityField { grid, values })
}
