//! Mesh files and scene files, good and bad.

use std::path::Path;

use ingrid::world::Scene;
use ingrid::world::mesh::{MeshError, load_mesh_file};
use ingrid::world::scene::SceneError;

const TRIANGLE_OBJ: &str =
    "# a quad\nv 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0.05\nf 1/1/1 2/2/2 3/3/3 4/4/4\n";

fn binary_stl(triangles: &[[[f32; 3]; 3]]) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend((triangles.len() as u32).to_le_bytes());
    for t in triangles {
        out.extend([0u8; 12]);
        for v in t {
            for c in v {
                out.extend(c.to_le_bytes());
            }
        }
        out.extend([0u8; 2]);
    }
    out
}

/// A one-triangle glTF with its buffer inline (base64 data URI).
fn triangle_gltf() -> String {
    let floats: [f32; 9] = [0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.1, 0.0];
    let bytes: Vec<u8> = floats.iter().flat_map(|f| f.to_le_bytes()).collect();
    const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut b64 = String::new();
    for chunk in bytes.chunks(3) {
        let n = chunk
            .iter()
            .enumerate()
            .fold(0u32, |n, (i, b)| n | (*b as u32) << (16 - 8 * i));
        for i in 0..4 {
            b64.push(if i <= chunk.len() {
                B64[(n >> (18 - 6 * i) & 63) as usize] as char
            } else {
                '='
            });
        }
    }
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
        "nodes":[{{"mesh":0,"translation":[0,0,0.5]}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[0.2,0.1,0]}}],
        "bufferViews":[{{"buffer":0,"byteLength":36}}],
        "buffers":[{{"byteLength":36,"uri":"data:application/octet-stream;base64,{b64}"}}]}}"#
    )
}

#[test]
fn obj_stl_and_gltf_files_load() {
    let tmp = tempfile::tempdir().unwrap();
    let obj = tmp.path().join("quad.obj");
    std::fs::write(&obj, TRIANGLE_OBJ).unwrap();
    let mesh = load_mesh_file(&obj).unwrap();
    assert_eq!((mesh.positions.len(), mesh.triangles.len()), (4, 2));

    let stl = tmp.path().join("two.stl");
    std::fs::write(
        &stl,
        binary_stl(&[
            [[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            [[0.0; 3], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
        ]),
    )
    .unwrap();
    assert_eq!(load_mesh_file(&stl).unwrap().triangles.len(), 2);

    let ascii = tmp.path().join("ascii.stl");
    std::fs::write(&ascii, "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n").unwrap();
    assert_eq!(load_mesh_file(&ascii).unwrap().triangles.len(), 1);

    let gltf = tmp.path().join("tri.gltf");
    std::fs::write(&gltf, triangle_gltf()).unwrap();
    let mesh = load_mesh_file(&gltf).unwrap();
    assert_eq!(mesh.triangles.len(), 1);
    assert!(
        mesh.positions.iter().all(|p| (p.z - 0.5).abs() < 1e-6),
        "node transform applied"
    );

    let ycb = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/meshes/ycb/025_mug.stl");
    assert_eq!(load_mesh_file(&ycb).unwrap().triangles.len(), 3000);
}

#[test]
fn unknown_formats_and_empty_meshes_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let ply = tmp.path().join("bunny.ply");
    std::fs::write(&ply, "ply\n").unwrap();
    assert!(matches!(
        load_mesh_file(&ply),
        Err(MeshError::UnknownFormat { .. })
    ));
    let empty = tmp.path().join("empty.obj");
    std::fs::write(&empty, "v 0 0 0\n").unwrap();
    let err = load_mesh_file(&empty).unwrap_err();
    assert!(
        matches!(err, MeshError::NoTriangles { .. }) && err.to_string().contains("empty.obj"),
        "{err}"
    );
    let broken = tmp.path().join("broken.stl");
    std::fs::write(&broken, [1u8; 90]).unwrap();
    assert!(
        load_mesh_file(&broken)
            .unwrap_err()
            .to_string()
            .contains("not a binary STL")
    );
    assert!(matches!(
        load_mesh_file(&tmp.path().join("missing.stl")),
        Err(MeshError::Io { .. })
    ));
}

fn scene_with(tmp: &Path, objects: &str) -> Result<Scene, SceneError> {
    let path = tmp.join("scene.json");
    std::fs::write(&path, format!(r#"{{"name": "t", "objects": [{objects}]}}"#)).unwrap();
    Scene::load(&path)
}

#[test]
fn bad_scenes_name_the_file_and_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let cube = |id: u16, x: f32| {
        format!(
            r#"{{"id": {id}, "name": "c{id}", "mesh": {{"box": {{"size": [0.05, 0.05, 0.05]}}}}, "position": [{x}, 0, 0], "color": [1, 0, 0]}}"#
        )
    };
    assert!(scene_with(tmp.path(), &cube(1, 0.0)).is_ok());

    let err = scene_with(tmp.path(), &cube(1, 0.4))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("scene.json")
            && err.contains("objects[0].position")
            && err.contains("outside the workspace"),
        "{err}"
    );

    let err = scene_with(tmp.path(), &format!("{}, {}", cube(1, 0.0), cube(1, 0.1)))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("objects[1].id") && err.contains("already used"),
        "{err}"
    );

    let file =
        r#"{"id": 1, "name": "m", "mesh": {"file": {"path": "nope.stl"}}, "color": [1, 1, 1]}"#;
    let err = scene_with(tmp.path(), file).unwrap_err().to_string();
    assert!(
        err.contains("objects[0].mesh") && err.contains("nope.stl"),
        "{err}"
    );

    std::fs::write(tmp.path().join("empty.obj"), "# nothing\n").unwrap();
    let file =
        r#"{"id": 1, "name": "m", "mesh": {"file": {"path": "empty.obj"}}, "color": [1, 1, 1]}"#;
    assert!(
        scene_with(tmp.path(), file)
            .unwrap_err()
            .to_string()
            .contains("no triangles")
    );

    let file = r#"{"id": 1, "name": "m", "mesh": {"file": {"path": "x.ply"}}, "color": [1, 1, 1]}"#;
    assert!(
        scene_with(tmp.path(), file)
            .unwrap_err()
            .to_string()
            .contains("unknown mesh format")
    );

    let path = tmp.path().join("scene.json");
    std::fs::write(&path, "{\"name\": \"t\", \"objects\": [").unwrap();
    let err = Scene::load(&path).unwrap_err();
    assert!(
        matches!(err, SceneError::Json { .. }) && err.to_string().contains("scene.json"),
        "{err}"
    );
}
