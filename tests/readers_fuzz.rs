//! Property test of every reader of a file the project reads (transforms.json, scene files,
//! field / visibility / points safetensors, tree.json, instances.json): valid files mutated at
//! random, byte by byte and value by value, give a result or an error, never a panic.
//! Deterministic (the project's `Rng`, fixed seeds), so a failure names a reproducible case.

mod common;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use glam::Vec3;
use ingrid::data::Dataset;
use ingrid::field::FeatureField;
use ingrid::field::GeometryField;
use ingrid::field::grid::GridParams;
use ingrid::field::io::{load_field, save_field};
use ingrid::field::points::{SurfacePoints, read_safetensors, write_safetensors};
use ingrid::identify::read_instances;
use ingrid::rng::Rng;
use ingrid::tree::read_tree;
use ingrid::visibility::{VisibilityField, load_visibility, save_visibility};
use ingrid::world::Scene;
use ingrid::world::synth::{SynthSettings, render_dataset};
use serde_json::{Value, json};

/// Values a mutation puts in place of a JSON value: wrong types, out-of-range and degenerate
/// numbers, empty and nested containers.
fn odd_value(rng: &mut Rng) -> Value {
    match rng.below(16) {
        0 => Value::Null,
        1 => json!(true),
        2 => json!(-1),
        3 => json!(0),
        4 => json!(1e30),
        5 => json!(-1e30),
        6 => json!(4_294_967_296u64),
        7 => json!(0.5),
        8 => json!("x"),
        9 => json!(""),
        10 => json!([]),
        11 => json!({}),
        12 => json!([1, 2, 3]),
        13 => json!([[0, 1], [2]]),
        14 => json!(u64::MAX),
        _ => json!(-0.0),
    }
}

/// JSON pointers of every value inside `v`.
fn pointers(v: &Value, at: String, out: &mut Vec<String>) {
    out.push(at.clone());
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                pointers(
                    x,
                    format!("{at}/{}", k.replace('~', "~0").replace('/', "~1")),
                    out,
                );
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                pointers(x, format!("{at}/{i}"), out);
            }
        }
        _ => {}
    }
}

/// 1-3 value-level mutations of `v`: a value replaced, a key or element removed, an element
/// duplicated.
fn mutate_json(v: &Value, rng: &mut Rng) -> Value {
    let mut v = v.clone();
    for _ in 0..1 + rng.below(3) {
        let mut all = Vec::new();
        pointers(&v, String::new(), &mut all);
        let at = &all[rng.below(all.len() as u32) as usize];
        let (parent, last) = match at.rfind('/') {
            Some(i) => (&at[..i], &at[i + 1..]),
            None => ("", ""),
        };
        let op = rng.below(4);
        match (v.pointer_mut(parent), op) {
            (Some(Value::Object(m)), 0) => {
                m.remove(&last.replace("~1", "/").replace("~0", "~"));
            }
            (Some(Value::Array(a)), 0 | 1) => {
                if let Ok(i) = last.parse::<usize>() {
                    if op == 0 {
                        a.remove(i);
                    } else {
                        let x = a[i].clone();
                        a.push(x);
                    }
                }
            }
            _ => {
                if let Some(x) = v.pointer_mut(at) {
                    *x = odd_value(rng);
                }
            }
        }
    }
    v
}

/// A byte-level mutation: truncation, flipped bytes or inserted bytes.
fn mutate_bytes(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = bytes.to_vec();
    match rng.below(3) {
        0 => b.truncate(rng.below(b.len() as u32 + 1) as usize),
        1 => {
            for _ in 0..1 + rng.below(8) {
                if !b.is_empty() {
                    let i = rng.below(b.len() as u32) as usize;
                    b[i] ^= 1 << rng.below(8);
                }
            }
        }
        _ => {
            let i = rng.below(b.len() as u32 + 1) as usize;
            let extra: Vec<u8> = (0..1 + rng.below(16))
                .map(|_| rng.below(256) as u8)
                .collect();
            b.splice(i..i, extra);
        }
    }
    b
}

/// A safetensors file with its JSON header mutated (lengths kept consistent), so that the
/// mutation reaches the validation behind the header parse.
fn mutate_safetensors_header(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let text = serde_json::to_vec(&mutate_json(&header, rng)).unwrap();
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend(text);
    out.extend_from_slice(&bytes[8 + n..]);
    out
}

/// Runs `read` on `cases` mutations of the file at `path` (restored afterwards) and fails
/// on the first panic, naming the case. Returns how many cases were refused.
fn fuzz(
    path: &Path,
    cases: u32,
    seed: u64,
    mutate: &dyn Fn(&[u8], &mut Rng) -> Vec<u8>,
    read: &dyn Fn() -> bool,
) -> u32 {
    let original = std::fs::read(path).unwrap();
    assert!(read(), "{}: the unmutated file is refused", path.display());
    let mut rng = Rng::new(seed);
    let mut refused = 0;
    for case in 0..cases {
        let bytes = mutate(&original, &mut rng);
        std::fs::write(path, &bytes).unwrap();
        match catch_unwind(AssertUnwindSafe(read)) {
            Ok(ok) => refused += !ok as u32,
            Err(_) => panic!(
                "{}: case {case} (seed {seed}) panicked on:\n{}",
                path.display(),
                String::from_utf8_lossy(&bytes[..bytes.len().min(4000)])
            ),
        }
    }
    std::fs::write(path, original).unwrap();
    eprintln!("{}: {refused} of {cases} mutations refused", path.display());
    refused
}

fn json_mutation(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    if rng.below(5) == 0 {
        return mutate_bytes(bytes, rng);
    }
    let v: Value = serde_json::from_slice(bytes).unwrap();
    serde_json::to_vec_pretty(&mutate_json(&v, rng)).unwrap()
}

fn safetensors_mutation(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    if rng.below(2) == 0 {
        mutate_bytes(bytes, rng)
    } else {
        mutate_safetensors_header(bytes, rng)
    }
}

#[test]
fn transforms_json_and_scene_files_never_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = Scene::load(&common::scene_path("stacked_cups")).unwrap();
    let mut settings = SynthSettings::for_scene(&scene);
    settings.rig.size = 16;
    settings.rig.train_views = 3;
    settings.rig.eval_views = 1;
    let data = tmp.path().join("data");
    render_dataset(&scene, &settings, &data, false, &|_, _| {}).unwrap();
    let refused = fuzz(
        &data.join("transforms.json"),
        1000,
        1,
        &json_mutation,
        &|| Dataset::open(&data).is_ok_and(|d| d.frames.iter().all(|f| d.load_images(f).is_ok())),
    );
    assert!(refused > 300, "only {refused} of 1000 mutations refused");

    let scene_file = tmp.path().join("scene.json");
    let text = serde_json::to_string_pretty(&scene.file_with_absolute_paths()).unwrap();
    std::fs::write(&scene_file, text).unwrap();
    let refused = fuzz(&scene_file, 1000, 2, &json_mutation, &|| {
        Scene::load(&scene_file).is_ok()
    });
    assert!(refused > 300, "only {refused} of 1000 mutations refused");
}

#[test]
fn run_files_never_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path();
    let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.04, 0.03, 0.02), 0.005);
    let mut rng = Rng::new(5);
    let mut field = GeometryField::new(grid, -3.0);
    field
        .values
        .iter_mut()
        .for_each(|v| *v += rng.range(-1.0, 1.0));
    let features = FeatureField {
        grid,
        dim: 2,
        values: (0..grid.voxel_count() * 6).map(|_| rng.f32()).collect(),
    };
    let field_path = run.join("field.safetensors");
    save_field(&field_path, &field, Some(&features), -4.6).unwrap();
    let refused = fuzz(&field_path, 1000, 3, &safetensors_mutation, &|| {
        load_field(&field_path).is_ok()
    });
    assert!(refused > 300, "field: only {refused} of 1000 refused");

    let vis_path = run.join("visibility.safetensors");
    let values = (0..grid.voxel_count())
        .map(|v| [rng.f32(), -1.0][v % 2])
        .collect();
    save_visibility(&vis_path, &VisibilityField { grid, values }).unwrap();
    let refused = fuzz(&vis_path, 1000, 4, &safetensors_mutation, &|| {
        load_visibility(&vis_path).is_ok()
    });
    assert!(refused > 300, "visibility: only {refused} of 1000 refused");

    let positions: Vec<Vec3> = (0..20)
        .map(|i| Vec3::new(0.002 * i as f32, 0.01, 0.01))
        .collect();
    let points = SurfacePoints::bare(positions, 0.005);
    let points_path = run.join("points.safetensors");
    write_safetensors(&points_path, &points).unwrap();
    let refused = fuzz(&points_path, 1000, 5, &safetensors_mutation, &|| {
        read_safetensors(&points_path).is_ok()
    });
    assert!(refused > 300, "points: only {refused} of 1000 refused");

    let node = |id: usize, parent: Option<usize>, children: Vec<usize>, points: Vec<u32>| {
        json!({"id": id, "parent": parent, "children": children, "level": "coarse",
            "also_levels": [], "bbox_min": [0.0, 0.0, 0.0], "bbox_max": [0.04, 0.02, 0.02],
            "centroid": [0.02, 0.01, 0.01], "point_count": points.len(), "points": points})
    };
    let tree = json!({
        "nodes": [node(0, None, vec![1, 2], (0..20).collect()),
            node(1, Some(0), vec![], (0..10).collect()), node(2, Some(0), vec![], (10..20).collect())],
        "roots": [0], "components": [[0]], "settings": {}});
    let tree_path = run.join("tree.json");
    std::fs::write(&tree_path, serde_json::to_string_pretty(&tree).unwrap()).unwrap();
    let refused = fuzz(&tree_path, 1000, 6, &json_mutation, &|| {
        read_tree(&tree_path, 20).is_ok()
    });
    assert!(refused > 300, "tree: only {refused} of 1000 refused");

    let instances = json!({
        "instances": [{"node": 1, "transform": [[1.0, 0.0, 0.0, 0.1], [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]], "translation_m": [0.1, 0.0, 0.0],
            "rotation_deg": 0.0, "moved": true, "error_px": 0.5, "forward_px": 0.4,
            "backward_px": 0.6}],
        "history": [], "converged": true, "chamfer_px": 0.5, "views": [0, 3], "data": "after",
        "seconds": 0.1, "settings": {}, "objective": "chamfer", "added_nodes": []});
    let instances_path = run.join("instances.json");
    std::fs::write(
        &instances_path,
        serde_json::to_string_pretty(&instances).unwrap(),
    )
    .unwrap();
    fuzz(&instances_path, 1000, 7, &json_mutation, &|| {
        read_instances(&instances_path, 3).is_ok()
    });
}
