//! A dataset from arrays in memory (a robot's own capture loop, Python's numpy): the same
//! folder `render` and `import` write, checked as they are, written atomically.

use std::path::{Path, PathBuf};

use glam::{Mat4, Vec3};

use super::TransformsJson;
use super::format::IntrinsicsJson;
use super::read::{pose_rows, rigid_pose};
use super::{DataError, Dataset, DatasetWriter, FrameJson, IngridMeta, MaskPaths, Split};

/// One view as arrays, row-major from the top-left pixel, `w x h` pixels.
#[derive(Debug, Clone)]
pub struct FrameArrays {
    /// RGB, 3 bytes per pixel.
    pub rgb: Vec<u8>,
    /// Camera-frame unit normals (OpenGL axes: +X right, +Y up, +Z towards the viewer), 3 per
    /// pixel; a zero vector is an unknown normal.
    pub normals: Vec<f32>,
    /// Label images of the coarse, mid and fine levels (0 = unlabelled).
    pub masks: [Vec<u16>; 3],
    /// Camera-to-world, OpenGL camera axes, metres, world +Z up with the table at z = 0.
    pub world_from_camera: Mat4,
    /// Pinhole intrinsics in pixels: fx, fy, cx, cy.
    pub intrinsics: [f32; 4],
    pub split: Split,
    /// Ground-truth depth in millimetres along the optical axis (0: none), for evaluation.
    pub depth_mm: Option<Vec<u16>>,
    /// Ground-truth object ids (0: none), for evaluation.
    pub instance: Option<Vec<u16>>,
}

/// The views and the box the fields are fitted in.
#[derive(Debug, Clone)]
pub struct DatasetArrays {
    pub width: u32,
    pub height: u32,
    pub frames: Vec<FrameArrays>,
    /// The workspace box, metres, world frame.
    pub workspace_min: Vec3,
    pub workspace_max: Vec3,
    /// Free-form: where the views came from (recorded as `ingrid.source`).
    pub source: Option<serde_json::Value>,
}

/// Writes `arrays` as a dataset folder at `out` (an existing one only with `overwrite` and
/// only where ingrid wrote it); every array is checked first, and the written folder is
/// opened as any dataset is before it takes `out`'s place. Errors name `out` and the field
/// (`frames[3].normals`).
pub fn write_arrays(
    arrays: &DatasetArrays,
    out: &Path,
    overwrite: bool,
) -> Result<PathBuf, DataError> {
    check(arrays, out)?;
    let writer = DatasetWriter::create(out, overwrite)?;
    let (w, h) = (arrays.width, arrays.height);
    let mut frames = Vec::with_capacity(arrays.frames.len());
    for (i, f) in arrays.frames.iter().enumerate() {
        let name = format!("frame_{i:04}");
        let rgb: Vec<[u8; 3]> = f.rgb.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        writer.write_rgb(&format!("images/{name}.png"), w, h, &rgb)?;
        let normals: Vec<Vec3> = f.normals.chunks_exact(3).map(Vec3::from_slice).collect();
        let normal_path = format!("normals/{name}.png");
        writer.write_normals(&normal_path, w, h, &normals)?;
        let mask = |level: &str| format!("masks/{level}/{name}.png");
        for (labels, level) in f.masks.iter().zip(["coarse", "mid", "fine"]) {
            writer.write_u16(&mask(level), w, h, labels)?;
        }
        let optional = |values: &Option<Vec<u16>>, folder: &str| -> Result<_, DataError> {
            let Some(values) = values else {
                return Ok(None);
            };
            let rel = format!("{folder}/{name}.png");
            writer.write_u16(&rel, w, h, values)?;
            Ok(Some(rel))
        };
        let [fx, fy, cx, cy] = f.intrinsics;
        frames.push(FrameJson {
            file_path: format!("images/{name}.png"),
            transform_matrix: pose_rows(&f.world_from_camera),
            normal_path,
            mask_paths: MaskPaths {
                coarse: mask("coarse"),
                mid: mask("mid"),
                fine: mask("fine"),
            },
            depth_file_path: optional(&f.depth_mm, "depth")?,
            instance_path: optional(&f.instance, "instances")?,
            split: f.split,
            intrinsics: IntrinsicsJson {
                fl_x: Some(fx),
                fl_y: Some(fy),
                cx: Some(cx),
                cy: Some(cy),
                w: Some(w),
                h: Some(h),
                ..Default::default()
            },
        });
    }
    writer.write_transforms(&TransformsJson {
        camera_model: Some("PINHOLE".into()),
        intrinsics: IntrinsicsJson::default(),
        frames,
        ingrid: IngridMeta {
            workspace_min: arrays.workspace_min.to_array(),
            workspace_max: arrays.workspace_max.to_array(),
            gt_objects: Vec::new(),
            source: arrays.source.clone(),
        },
    })?;
    Dataset::open(writer.staged_dir())?;
    writer.finish()
}

/// The first array that does not fit: wrong length, a pose that is not a rigid motion, an
/// intrinsic that is not a positive number, a normal that is neither unit nor zero.
fn check(a: &DatasetArrays, out: &Path) -> Result<(), DataError> {
    let fail = |field: String, message: String| Err(DataError::new(out, field, message));
    if a.width == 0 || a.height == 0 {
        return fail("width".into(), format!("{} x {} pixels", a.width, a.height));
    }
    if a.frames.is_empty() {
        return fail("frames".into(), "no frame".into());
    }
    let (lo, hi) = (a.workspace_min, a.workspace_max);
    if !(lo.is_finite() && hi.is_finite() && lo.cmplt(hi).all()) {
        return fail(
            "workspace".into(),
            format!("min {lo} must lie below max {hi} on every axis, in metres"),
        );
    }
    let pixels = a.width as usize * a.height as usize;
    for (i, f) in a.frames.iter().enumerate() {
        let field = |name: &str| format!("frames[{i}].{name}");
        let sizes = [
            ("rgb", f.rgb.len(), 3 * pixels),
            ("normals", f.normals.len(), 3 * pixels),
            ("masks.coarse", f.masks[0].len(), pixels),
            ("masks.mid", f.masks[1].len(), pixels),
            ("masks.fine", f.masks[2].len(), pixels),
            (
                "depth_mm",
                f.depth_mm.as_ref().map_or(pixels, Vec::len),
                pixels,
            ),
            (
                "instance",
                f.instance.as_ref().map_or(pixels, Vec::len),
                pixels,
            ),
        ];
        for (name, len, expected) in sizes {
            if len != expected {
                let size = format!("{} x {}", a.width, a.height);
                return fail(
                    field(name),
                    format!("{len} values, {size} needs {expected}"),
                );
            }
        }
        if let Err(problem) = rigid_pose(&pose_rows(&f.world_from_camera)) {
            return fail(field("world_from_camera"), problem);
        }
        if !f.intrinsics.iter().all(|v| v.is_finite())
            || f.intrinsics[0] <= 0.0
            || f.intrinsics[1] <= 0.0
        {
            return fail(
                field("intrinsics"),
                format!(
                    "fx, fy, cx, cy = {:?}: focal lengths must be positive pixels",
                    f.intrinsics
                ),
            );
        }
        let bad = f.normals.chunks_exact(3).position(|n| {
            let len = Vec3::from_slice(n).length();
            !(len == 0.0 || (len - 1.0).abs() <= 0.01)
        });
        if let Some(p) = bad {
            let (x, y) = (p % a.width as usize, p / a.width as usize);
            return fail(
                field("normals"),
                format!("pixel ({x}, {y}) is neither a unit vector nor zero (unknown)"),
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4 x 3 view 0.5 m above the origin looking down.
    fn frame() -> FrameArrays {
        let pixels = 12;
        FrameArrays {
            rgb: vec![128; 3 * pixels],
            normals: [0.0, 0.0, 1.0].repeat(pixels),
            masks: [vec![1; pixels], vec![1; pixels], vec![2; pixels]],
            world_from_camera: Mat4::from_translation(Vec3::new(0.0, 0.0, 0.5)),
            intrinsics: [4.0, 4.0, 2.0, 1.5],
            split: Split::Train,
            depth_mm: Some(vec![500; pixels]),
            instance: None,
        }
    }

    fn arrays(frames: Vec<FrameArrays>) -> DatasetArrays {
        DatasetArrays {
            width: 4,
            height: 3,
            frames,
            workspace_min: Vec3::new(-0.1, -0.1, 0.0),
            workspace_max: Vec3::new(0.1, 0.1, 0.1),
            source: None,
        }
    }

    #[test]
    fn arrays_read_back_as_the_dataset_they_describe() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("data");
        let mut second = frame();
        second.split = Split::Eval;
        second.masks[2][5] = 0;
        write_arrays(&arrays(vec![frame(), second]), &out, false).unwrap();
        let data = Dataset::open(&out).unwrap();
        assert_eq!(data.frames.len(), 2);
        assert_eq!(data.frames_in(Split::Eval).count(), 1);
        let f = &data.frames[1];
        let pose = Mat4::from_translation(Vec3::new(0.0, 0.0, 0.5));
        assert_eq!(f.camera.world_from_camera, pose);
        assert_eq!(f.camera.intrinsics.fl_x, 4.0);
        let images = data.load_images(f).unwrap();
        assert_eq!(images.masks[2][5], 0);
        assert_eq!(images.masks[2][4], 2);
        assert!((images.normal[0] - Vec3::Z).length() < 1e-4);
        assert_eq!(images.depth.as_ref().map(|d| d[0]), Some(0.5));
        // a second write needs overwrite
        let again = write_arrays(&arrays(vec![frame()]), &out, false).unwrap_err();
        assert_eq!(again.field, "--out");
        write_arrays(&arrays(vec![frame()]), &out, true).unwrap();
        assert_eq!(Dataset::open(&out).unwrap().frames.len(), 1);
    }

    /// What makes a frame bad.
    type Spoil = fn(&mut FrameArrays);

    #[test]
    fn a_bad_array_names_its_frame_and_field_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("data");
        let cases: [(Spoil, &str); 8] = [
            (|f| f.rgb.truncate(5), "frames[1].rgb"),
            (|f| f.masks[1].push(0), "frames[1].masks.mid"),
            (|f| f.normals[4] = 0.5, "frames[1].normals"),
            (|f| f.intrinsics[0] = -1.0, "frames[1].intrinsics"),
            (|f| f.intrinsics[2] = f32::NAN, "frames[1].intrinsics"),
            (
                |f| f.world_from_camera = Mat4::from_scale(Vec3::splat(2.0)),
                "frames[1].world_from_camera",
            ),
            (
                |f| f.world_from_camera.x_axis.w = 1.0,
                "frames[1].world_from_camera",
            ),
            (|f| f.depth_mm = Some(vec![0; 2]), "frames[1].depth_mm"),
        ];
        for (spoil, field) in cases {
            let mut bad = frame();
            spoil(&mut bad);
            let e = write_arrays(&arrays(vec![frame(), bad]), &out, false).unwrap_err();
            assert_eq!(e.field, field, "{e}");
            assert!(!out.exists(), "{field}: nothing written");
        }
        let mut flat = arrays(vec![frame()]);
        flat.workspace_max.z = 0.0;
        let e = write_arrays(&flat, &out, false).unwrap_err();
        assert_eq!(e.field, "workspace");
        assert_eq!(
            write_arrays(&arrays(vec![]), &out, false)
                .unwrap_err()
                .field,
            "frames"
        );
    }
}
