//! Saving and loading fields as safetensors (https://huggingface.co/docs/safetensors): an
//! 8-byte little-endian header length, a JSON header naming each tensor's dtype, shape and byte
//! range, then the raw little-endian data. Readable from Python with `safetensors.numpy.load_file`.
//!
//! `field.safetensors` holds `density` [nz, ny, nx] (raw, before softplus + shift),
//! `normal` [nz, ny, nx, 3] (raw, decoded as 2 sigmoid(k) - 1) and, when trained, `features`
//! [nz, ny, nx, 3, D] (levels coarse, mid, fine); the grid geometry and the activation shift
//! are in `__metadata__` (`origin`, `voxel_size`, `dims`, `shift`). See docs/run-folder.md.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::{Value, json};

use super::feature_step::FeatureField;
use super::geometry_step::GeometryField;
use super::grid::GridParams;

#[derive(Debug, thiserror::Error)]
#[error("{}: {field}: {message}", path.display())]
pub struct FieldFileError {
    pub path: std::path::PathBuf,
    pub field: String,
    pub message: String,
}

fn err(path: &Path, field: &str, message: impl Into<String>) -> FieldFileError {
    FieldFileError {
        path: path.into(),
        field: field.into(),
        message: message.into(),
    }
}

/// Writes the fields atomically (temporary file, then rename).
pub fn save_field(
    path: &Path,
    field: &GeometryField,
    features: Option<&FeatureField>,
    shift: f32,
) -> Result<(), FieldFileError> {
    let g = &field.grid;
    let [nx, ny, nz] = g.dims;
    let v = g.voxel_count();
    let mut header = BTreeMap::new();
    if let Some(f) = features {
        let end = 16 * v + 4 * f.values.len();
        header.insert(
            "features".to_string(),
            json!({"dtype": "F32", "shape": [nz, ny, nx, 3, f.dim], "data_offsets": [16 * v, end]}),
        );
    }
    header.insert(
        "density".to_string(),
        json!({"dtype": "F32", "shape": [nz, ny, nx], "data_offsets": [0, 4 * v]}),
    );
    header.insert(
        "normal".to_string(),
        json!({"dtype": "F32", "shape": [nz, ny, nx, 3], "data_offsets": [4 * v, 16 * v]}),
    );
    header.insert(
        "__metadata__".to_string(),
        json!({"origin": serde_json::to_string(&g.origin).unwrap_or_default(), "voxel_size": g.voxel_size.to_string(),
               "dims": serde_json::to_string(&g.dims).unwrap_or_default(), "shift": shift.to_string(), "format": "ingrid geometry v1"}),
    );
    let mut text =
        serde_json::to_string(&header).map_err(|e| err(path, "header", e.to_string()))?;
    while text.len() % 8 != 0 {
        text.push(' ');
    }
    let mut bytes = Vec::with_capacity(8 + text.len() + 4 * field.values.len());
    bytes.extend((text.len() as u64).to_le_bytes());
    bytes.extend(text.as_bytes());
    bytes.extend(field.values.iter().flat_map(|x| x.to_le_bytes()));
    if let Some(f) = features {
        bytes.extend(f.values.iter().flat_map(|x| x.to_le_bytes()));
    }
    crate::atomic::write(path, &bytes).map_err(|e| err(path, "(file)", e.to_string()))
}

/// Writes named tensors (dtype, shape, little-endian bytes) and `metadata` (string values)
/// as one safetensors file, atomically.
pub fn write_tensors(
    path: &Path,
    tensors: &[(&str, &str, Vec<usize>, Vec<u8>)],
    metadata: Value,
) -> Result<(), FieldFileError> {
    let mut header = BTreeMap::new();
    let mut offset = 0;
    for (name, dtype, shape, data) in tensors {
        header.insert(
            name.to_string(),
            json!({"dtype": dtype, "shape": shape, "data_offsets": [offset, offset + data.len()]}),
        );
        offset += data.len();
    }
    header.insert("__metadata__".into(), metadata);
    let mut text =
        serde_json::to_string(&header).map_err(|e| err(path, "header", e.to_string()))?;
    while text.len() % 8 != 0 {
        text.push(' ');
    }
    let mut bytes = (text.len() as u64).to_le_bytes().to_vec();
    bytes.extend(text.into_bytes());
    tensors.iter().for_each(|t| bytes.extend(&t.3));
    crate::atomic::write(path, &bytes).map_err(|e| err(path, "(file)", e.to_string()))
}

/// A safetensors file read whole: its JSON header and its data section.
pub struct SafeTensors {
    path: std::path::PathBuf,
    pub header: Value,
    data: Vec<u8>,
}

impl SafeTensors {
    pub fn read(path: &Path) -> Result<Self, FieldFileError> {
        let mut bytes = crate::input::read(path)
            .map_err(|e| err(path, "(file)", format!("cannot read: {e}")))?;
        let n = bytes
            .get(..8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as usize)
            .ok_or_else(|| err(path, "header", "file too short"))?;
        let header: Value = bytes
            .get(8..8usize.saturating_add(n))
            .ok_or_else(|| err(path, "header", "header length exceeds the file"))
            .and_then(|h| {
                serde_json::from_slice(h).map_err(|e| err(path, "header", e.to_string()))
            })?;
        let data = bytes.split_off(8 + n);
        Ok(Self {
            path: path.into(),
            header,
            data,
        })
    }

    /// The raw bytes of tensor `name`, checked to hold `count` values of `dtype` (4 bytes each),
    /// with a shape of that many values and offsets inside the file.
    fn bytes(&self, name: &str, dtype: &str, count: usize) -> Result<&[u8], FieldFileError> {
        let path = &self.path;
        let tensor = &self.header[name];
        let range: [usize; 2] = serde_json::from_value(tensor["data_offsets"].clone())
            .map_err(|e| err(path, name, format!("missing or malformed: {e}")))?;
        if tensor["dtype"] != dtype {
            let message = format!("dtype {}, expected {dtype}", tensor["dtype"]);
            return Err(err(path, &format!("{name}.dtype"), message));
        }
        let shape: Option<Vec<u64>> = tensor["shape"]
            .as_array()
            .and_then(|s| s.iter().map(Value::as_u64).collect());
        let values = shape
            .as_ref()
            .and_then(|s| s.iter().try_fold(1u64, |a, &d| a.checked_mul(d)));
        if values != Some(count as u64) {
            let message = format!(
                "{} holds {} values, expected {count} (the grid or point count the file's \
                 metadata gives)",
                tensor["shape"],
                values.map_or("an unknown number of".into(), |v| v.to_string())
            );
            return Err(err(path, &format!("{name}.shape"), message));
        }
        let fits = range[0] <= range[1] && range[1] <= self.data.len();
        if !fits || range[1] - range[0] != 4 * count {
            let message = format!("expected {count} {dtype} values inside the file");
            return Err(err(path, &format!("{name}.data_offsets"), message));
        }
        Ok(&self.data[range[0]..range[1]])
    }

    pub fn f32s(&self, name: &str, count: usize) -> Result<Vec<f32>, FieldFileError> {
        let b = self.bytes(name, "F32", count)?;
        Ok(b.chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }

    pub fn u32s(&self, name: &str, count: usize) -> Result<Vec<u32>, FieldFileError> {
        let b = self.bytes(name, "U32", count)?;
        Ok(b.chunks_exact(4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }

    /// Dimension `axis` of tensor `name`'s shape.
    pub fn shape(&self, name: &str, axis: usize) -> Option<usize> {
        self.header[name]["shape"]
            .as_array()
            .and_then(|s| s.get(axis))
            .and_then(Value::as_u64)
            .map(|d| d as usize)
    }

    pub fn error(&self, field: &str, message: impl Into<String>) -> FieldFileError {
        err(&self.path, field, message)
    }
}

/// The contents of a `field.safetensors`.
pub struct FieldFile {
    pub geometry: GeometryField,
    pub features: Option<FeatureField>,
    pub shift: f32,
}

/// Reads a file written by `save_field`.
pub fn load_field(path: &Path) -> Result<FieldFile, FieldFileError> {
    let file = SafeTensors::read(path)?;
    let header = &file.header;
    let meta = &header["__metadata__"];
    let parse = |key: &str| -> Result<Value, FieldFileError> {
        let text = meta[key]
            .as_str()
            .ok_or_else(|| err(path, &format!("__metadata__.{key}"), "missing"))?;
        serde_json::from_str(text)
            .map_err(|e| err(path, &format!("__metadata__.{key}"), e.to_string()))
    };
    let origin: [f32; 3] = serde_json::from_value(parse("origin")?)
        .map_err(|e| err(path, "__metadata__.origin", e.to_string()))?;
    let dims: [u32; 3] = serde_json::from_value(parse("dims")?)
        .map_err(|e| err(path, "__metadata__.dims", e.to_string()))?;
    let voxel_size = parse("voxel_size")?
        .as_f64()
        .ok_or_else(|| err(path, "__metadata__.voxel_size", "not a number"))?
        as f32;
    let shift = parse("shift")?
        .as_f64()
        .ok_or_else(|| err(path, "__metadata__.shift", "not a number"))? as f32;
    let grid = GridParams {
        origin,
        voxel_size,
        dims,
        _pad: 0,
    };
    if let Some((key, message)) = grid.problem() {
        return Err(err(path, &format!("__metadata__.{key}"), message));
    }
    if !shift.is_finite() {
        return Err(err(path, "__metadata__.shift", "not finite"));
    }
    let v = grid.voxel_count();
    let tensor = |name: &str, count: usize| -> Result<Vec<f32>, FieldFileError> {
        let values = file.f32s(name, count)?;
        match values.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(err(path, name, format!("value {i} is not finite"))),
            None => Ok(values),
        }
    };
    let mut values = tensor("density", v)?;
    values.extend(tensor("normal", 3 * v)?);
    let features = match file.shape("features", 4) {
        Some(dim) if dim == 0 || dim > crate::gpu::constants::MAX_FEATURE_DIM as usize => {
            let max = crate::gpu::constants::MAX_FEATURE_DIM;
            return Err(err(
                path,
                "features",
                format!("{dim} channels per level; 1..={max} are supported"),
            ));
        }
        Some(dim) => Some(FeatureField {
            grid,
            dim,
            values: tensor("features", v * 3 * dim)?,
        }),
        None => None,
    };
    Ok(FieldFile {
        geometry: GeometryField { grid, values },
        features,
        shift,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn geometry_round_trips() {
        let grid =
            GridParams::covering(Vec3::new(-0.1, 0.0, 0.0), Vec3::new(0.1, 0.05, 0.03), 0.01);
        let mut field = GeometryField::new(grid, -2.0);
        field
            .values
            .iter_mut()
            .enumerate()
            .for_each(|(i, x)| *x += i as f32 * 1e-3);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("field.safetensors");
        let features = FeatureField::random(grid, 4, 1);
        save_field(&path, &field, Some(&features), -4.5).unwrap();
        let back = load_field(&path).unwrap();
        let expected = (field.clone(), Some(features), -4.5);
        assert_eq!((back.geometry, back.features, back.shift), expected);
        save_field(&path, &field, None, -4.5).unwrap();
        assert!(load_field(&path).unwrap().features.is_none());
        std::fs::write(&path, b"garbage").unwrap();
        let err = load_field(&path).err().unwrap().to_string();
        assert!(err.contains("field.safetensors"), "{err}");
    }

    /// A header is checked against itself and its data: each bad one is refused naming the
    /// field, never accepted or left to panic a later stage.
    #[test]
    fn bad_headers_and_values_are_refused_by_field() {
        let grid = GridParams::covering(Vec3::ZERO, Vec3::splat(0.03), 0.01);
        let field = GeometryField::new(grid, -2.0);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("field.safetensors");
        let bad_grids: [(&str, GridParams); 5] = [
            (
                "voxel_size",
                GridParams {
                    voxel_size: 0.0,
                    ..grid
                },
            ),
            (
                "voxel_size",
                GridParams {
                    voxel_size: -0.01,
                    ..grid
                },
            ),
            (
                "voxel_size",
                GridParams {
                    voxel_size: f32::NAN,
                    ..grid
                },
            ),
            (
                "origin",
                GridParams {
                    origin: [f32::INFINITY, 0.0, 0.0],
                    ..grid
                },
            ),
            (
                "dims",
                GridParams {
                    dims: [1, 4, 4],
                    ..grid
                },
            ),
        ];
        for (key, g) in bad_grids {
            let f = GeometryField {
                grid: g,
                values: vec![0.0; g.voxel_count() * GeometryField::CHANNELS],
            };
            save_field(&path, &f, None, -4.5).unwrap();
            let err = load_field(&path).err().unwrap().to_string();
            assert!(err.contains(&format!("__metadata__.{key}")), "{key}: {err}");
        }
        // dims that disagree with the data
        let wrong = GeometryField {
            grid: GridParams {
                dims: [5, 4, 4],
                ..grid
            },
            values: field.values.clone(),
        };
        save_field(&path, &wrong, None, -4.5).unwrap();
        assert!(load_field(&path).is_err());
        // a NaN density, a non-finite shift
        let mut nan = field.clone();
        nan.values[3] = f32::NAN;
        save_field(&path, &nan, None, -4.5).unwrap();
        let err = load_field(&path).err().unwrap().to_string();
        assert!(err.contains("density") && err.contains("value 3"), "{err}");
        save_field(&path, &field, None, f32::INFINITY).unwrap();
        let err = load_field(&path).err().unwrap().to_string();
        assert!(err.contains("shift"), "{err}");
        // a tensor's shape or dtype that disagrees with the data it points to
        for (key, value, field_name) in [
            ("shape", serde_json::json!([1000000, 4, 4]), "density.shape"),
            ("shape", serde_json::json!("big"), "density.shape"),
            ("dtype", serde_json::json!("F64"), "density.dtype"),
        ] {
            save_field(&path, &field, None, -4.5).unwrap();
            let mut file = SafeTensors::read(&path).unwrap();
            file.header["density"][key] = value;
            let header = serde_json::to_string(&file.header).unwrap();
            let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
            bytes.extend(header.as_bytes());
            bytes.extend(&file.data);
            std::fs::write(&path, bytes).unwrap();
            let err = load_field(&path).err().unwrap().to_string();
            assert!(err.contains(field_name), "{key}: {err}");
        }
    }
}
