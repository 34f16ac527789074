//! Saving and loading fields as safetensors (https://huggingface.co/docs/safetensors): an
//! 8-byte little-endian header length, a JSON header naming each tensor's dtype, shape and byte
//! range, then the raw little-endian data. Written and read through the `safetensors` crate
//! (reads memory-mapped); readable from Python with `safetensors.numpy.load_file`.
//!
//! `field.safetensors` holds `density` [nz, ny, nx] (raw, before softplus + shift),
//! `normal` [nz, ny, nx, 3] (raw, decoded as 2 sigmoid(k) - 1) and, when trained, `features`
//! [nz, ny, nx, 3, D] (levels coarse, mid, fine); the grid geometry and the activation shift
//! are in `__metadata__` (`origin`, `voxel_size`, `dims`, `shift`). See docs/run-folder.md.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, View};
use serde_json::{Value, json};

use super::FeatureField;
use super::GeometryField;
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
    let [nx, ny, nz] = g.dims.map(|d| d as usize);
    let v = g.voxel_count();
    let bytes =
        |values: &[f32]| -> Vec<u8> { values.iter().flat_map(|x| x.to_le_bytes()).collect() };
    let mut tensors = vec![
        (
            "density",
            "F32",
            vec![nz, ny, nx],
            bytes(&field.values[..v]),
        ),
        (
            "normal",
            "F32",
            vec![nz, ny, nx, 3],
            bytes(&field.values[v..]),
        ),
    ];
    if let Some(f) = features {
        tensors.push((
            "features",
            "F32",
            vec![nz, ny, nx, 3, f.dim],
            bytes(&f.values),
        ));
    }
    let metadata = json!({
        "origin": serde_json::to_string(&g.origin).unwrap_or_default(),
        "voxel_size": g.voxel_size.to_string(),
        "dims": serde_json::to_string(&g.dims).unwrap_or_default(),
        "shift": shift.to_string(),
        "format": "ingrid geometry v1",
    });
    write_tensors(path, &tensors, metadata)
}

/// One tensor to write: its bytes, borrowed.
struct Raw<'a> {
    dtype: Dtype,
    shape: &'a [usize],
    data: &'a [u8],
}

impl View for Raw<'_> {
    fn dtype(&self) -> Dtype {
        self.dtype
    }

    fn shape(&self) -> &[usize] {
        self.shape
    }

    fn data(&self) -> std::borrow::Cow<'_, [u8]> {
        self.data.into()
    }

    fn data_len(&self) -> usize {
        self.data.len()
    }
}

fn dtype_of(name: &str) -> Option<Dtype> {
    match name {
        "F32" => Some(Dtype::F32),
        "U32" => Some(Dtype::U32),
        _ => None,
    }
}

/// Writes named tensors (dtype `F32` or `U32`, shape, little-endian bytes) and `metadata` (a
/// JSON object of strings) as one safetensors file, atomically.
pub fn write_tensors(
    path: &Path,
    tensors: &[(&str, &str, Vec<usize>, Vec<u8>)],
    metadata: Value,
) -> Result<(), FieldFileError> {
    let views = tensors
        .iter()
        .map(|(name, dtype, shape, data)| {
            let dtype = dtype_of(dtype).ok_or_else(|| {
                err(
                    path,
                    &format!("{name}.dtype"),
                    format!("{dtype} is not written"),
                )
            })?;
            Ok((*name, Raw { dtype, shape, data }))
        })
        .collect::<Result<Vec<_>, FieldFileError>>()?;
    let info: HashMap<String, String> = metadata
        .as_object()
        .into_iter()
        .flatten()
        .map(|(k, v)| {
            (
                k.clone(),
                v.as_str().map_or_else(|| v.to_string(), str::to_string),
            )
        })
        .collect();
    let bytes = safetensors::serialize(views, Some(info))
        .map_err(|e| err(path, "header", e.to_string()))?;
    crate::atomic::write(path, &bytes).map_err(|e| err(path, "(file)", e.to_string()))
}

/// A safetensors file, memory-mapped and checked by the `safetensors` crate: its header (the
/// tensors' dtypes, shapes and byte ranges, and `__metadata__`) and its data.
pub struct SafeTensors {
    path: std::path::PathBuf,
    map: memmap2::Mmap,
    /// Where the data section starts in the file.
    start: usize,
    meta: safetensors::tensor::Metadata,
}

impl SafeTensors {
    pub fn read(path: &Path) -> Result<Self, FieldFileError> {
        let file = crate::input::open(path)
            .map_err(|e| err(path, "(file)", format!("cannot read: {e}")))?;
        // SAFETY: the map is only read. ingrid replaces its outputs by renaming a new file
        // over the old, which leaves a mapped file intact; another program truncating it in
        // place while it is read could fault, as with any memory-mapped reader.
        let map = unsafe { memmap2::Mmap::map(&file) }
            .map_err(|e| err(path, "(file)", format!("cannot map: {e}")))?;
        let (n, meta) = safetensors::SafeTensors::read_metadata(&map).map_err(|e| {
            let (field, message) = diagnose(&map).unwrap_or(("header".into(), e.to_string()));
            err(path, &field, message)
        })?;
        Ok(Self {
            path: path.into(),
            map,
            start: 8 + n,
            meta,
        })
    }

    /// The raw bytes of tensor `name`, checked to hold `count` values of `dtype` (4 bytes each).
    fn bytes(&self, name: &str, dtype: &str, count: usize) -> Result<&[u8], FieldFileError> {
        let path = &self.path;
        let info = self
            .meta
            .info(name)
            .ok_or_else(|| err(path, name, "missing"))?;
        if Some(info.dtype) != dtype_of(dtype) {
            let message = format!("dtype {}, expected {dtype}", info.dtype);
            return Err(err(path, &format!("{name}.dtype"), message));
        }
        let values = info.shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        if values != Some(count) {
            let message = format!(
                "{:?} holds {} values, expected {count} (the grid or point count the file's \
                 metadata gives)",
                info.shape,
                values.map_or("an unknown number of".into(), |v| v.to_string())
            );
            return Err(err(path, &format!("{name}.shape"), message));
        }
        let (a, b) = info.data_offsets;
        // the crate checked the offsets against the shapes and the file's length
        Ok(&self.map[self.start + a..self.start + b])
    }

    /// The string `key` of the header's `__metadata__`.
    pub fn metadata(&self, key: &str) -> Option<&str> {
        self.meta.metadata().as_ref()?.get(key).map(String::as_str)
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
        self.meta.info(name)?.shape.get(axis).copied()
    }

    pub fn error(&self, field: &str, message: impl Into<String>) -> FieldFileError {
        err(&self.path, field, message)
    }
}

/// Which tensor of a header the crate refused, and why, where one entry says so: a dtype it
/// does not know, a shape that is no list of sizes, or a shape that disagrees with the byte
/// range it points to (the crate's own error names no tensor).
fn diagnose(bytes: &[u8]) -> Option<(String, String)> {
    let n = u64::from_le_bytes(bytes.get(..8)?.try_into().ok()?) as usize;
    let header: Value = serde_json::from_slice(bytes.get(8..8usize.checked_add(n)?)?).ok()?;
    let data_len = (bytes.len() - 8 - n) as u64;
    for (name, t) in header.as_object()? {
        if name == "__metadata__" {
            continue;
        }
        if !t.is_object() {
            let message = "not a tensor (an object with dtype, shape and data_offsets)";
            return Some((name.clone(), message.into()));
        }
        let Ok(dtype) = serde_json::from_value::<Dtype>(t["dtype"].clone()) else {
            let message = format!("{} is no dtype", t["dtype"]);
            return Some((format!("{name}.dtype"), message));
        };
        let shape: Option<Vec<u64>> = t["shape"]
            .as_array()
            .and_then(|s| s.iter().map(Value::as_u64).collect());
        let Some(shape) = shape else {
            return Some((
                format!("{name}.shape"),
                format!("{} is no list of sizes", t["shape"]),
            ));
        };
        let range: Option<[u64; 2]> = serde_json::from_value(t["data_offsets"].clone()).ok();
        let Some([a, b]) = range else {
            return Some((
                format!("{name}.data_offsets"),
                "missing or malformed".into(),
            ));
        };
        if a > b || b > data_len {
            let message = format!("{a}..{b} is not inside the {data_len} bytes of data");
            return Some((format!("{name}.data_offsets"), message));
        }
        let values = shape.iter().try_fold(1u64, |x, &d| x.checked_mul(d));
        let bits_as = |bits: usize| values.and_then(|v| v.checked_mul(bits as u64));
        let range_bits = (b - a).checked_mul(8);
        if bits_as(dtype.bitsize()) != range_bits {
            // the shape fits as the 4-byte values ingrid writes: the dtype is what is wrong
            if bits_as(32) == range_bits {
                let message = format!(
                    "{}: the shape fills its byte range with 4-byte values",
                    t["dtype"]
                );
                return Some((format!("{name}.dtype"), message));
            }
            let message = format!(
                "{shape:?} of {} does not fill its byte range {a}..{b}",
                t["dtype"]
            );
            return Some((format!("{name}.shape"), message));
        }
    }
    None
}

/// The contents of a `field.safetensors`.
pub struct FieldFile {
    pub geometry: GeometryField,
    pub features: Option<FeatureField>,
    pub shift: f32,
}

impl FieldFile {
    /// How the field is marched: DVGO's defaults for its grid, with the shift it was fitted with.
    pub fn march(&self) -> super::kernels::raymarch::MarchSettings {
        super::kernels::raymarch::MarchSettings {
            shift: self.shift,
            ..super::kernels::raymarch::MarchSettings::for_voxel(self.geometry.grid.voxel_size)
        }
    }
}

/// Reads a file written by `save_field`.
pub fn load_field(path: &Path) -> Result<FieldFile, FieldFileError> {
    let file = SafeTensors::read(path)?;
    let parse = |key: &str| -> Result<Value, FieldFileError> {
        let text = file
            .metadata(key)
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
        // dims that disagree with the data: the writer refuses them (the crate checks every
        // shape against its bytes), so no such file is written; a file edited so is refused
        // below
        let wrong = GeometryField {
            grid: GridParams {
                dims: [5, 4, 4],
                ..grid
            },
            values: field.values.clone(),
        };
        let before = std::fs::read(&path).unwrap();
        assert!(save_field(&path, &wrong, None, -4.5).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), before, "nothing written");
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
            let bytes = std::fs::read(&path).unwrap();
            let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
            let mut header: Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
            header["density"][key] = value;
            let text = serde_json::to_string(&header).unwrap();
            let mut edited = (text.len() as u64).to_le_bytes().to_vec();
            edited.extend(text.as_bytes());
            edited.extend(&bytes[8 + n..]);
            std::fs::write(&path, edited).unwrap();
            let err = load_field(&path).err().unwrap().to_string();
            assert!(err.contains(field_name), "{key}: {err}");
        }
    }
}
