//! `RUN/instances.ply`: the run's surface points labelled with INGRID's answer, for viewers
//! (MeshLab, Open3D, CloudCompare) and a robot stack's own grasp planner. Binary little-endian
//! PLY, positions in metres in the world frame before the interaction (+Z up, the table at
//! z = 0); per point: `x y z nx ny nz` (float), `red green blue` (uchar, one colour per
//! instance, grey for none), `instance` (int: the index into the answer, -1 for a point in no
//! instance), `node` (int: the instance's node in tree.json extended by instances.json's
//! `added_nodes`, -1 for none), `component` (int: tree.json's connected component, -1 for
//! none) and `resolved` (uchar: 1 where the interaction resolved the component, 0 for a
//! passive guess). The answer is Table II's `ingrid` set: per component, the identified
//! instances where the interaction resolved it, else the passive level's nodes.

use std::path::Path;

use super::{ComponentAnswer, InstancesFileError};
use crate::field::points::SurfacePoints;
use crate::tree::Tree;

/// The colour of a point in no instance.
const UNLABELLED: [u8; 3] = [128, 128, 128];

/// One point's labels; `None` for a point in no instance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLabel {
    pub instance: usize,
    pub node: usize,
    pub component: usize,
    pub resolved: bool,
}

/// Each point's labels under `answer` (nodes of `extended`, the tree with the identification's
/// added nodes). A point in two instances (nodes of different components never share points;
/// within one, the answer's nodes are disjoint) keeps the first.
pub fn point_labels(
    points: usize,
    extended: &Tree,
    answer: &[ComponentAnswer],
) -> Vec<Option<PointLabel>> {
    let mut labels = vec![None; points];
    let instances = answer
        .iter()
        .enumerate()
        .flat_map(|(c, a)| a.nodes.iter().map(move |&n| (c, a.resolved, n)));
    for (instance, (component, resolved, node)) in instances.enumerate() {
        for &p in extended.nodes.get(node).map_or(&[][..], |n| &n.points) {
            if let Some(slot @ None) = labels.get_mut(p as usize) {
                *slot = Some(PointLabel {
                    instance,
                    node,
                    component,
                    resolved,
                });
            }
        }
    }
    labels
}

/// Writes the labelled points (module documentation) to `path` atomically.
pub fn write_labelled_ply(
    path: &Path,
    points: &SurfacePoints,
    labels: &[Option<PointLabel>],
) -> Result<(), InstancesFileError> {
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment ingrid instances: surface points before the \
         interaction, metres, world +Z up\nelement vertex {}\n",
        points.positions.len()
    );
    for name in ["x", "y", "z", "nx", "ny", "nz"] {
        header += &format!("property float {name}\n");
    }
    for name in ["red", "green", "blue"] {
        header += &format!("property uchar {name}\n");
    }
    for name in ["instance", "node", "component"] {
        header += &format!("property int {name}\n");
    }
    header += "property uchar resolved\nend_header\n";
    let mut bytes = header.into_bytes();
    let index = |i: Option<usize>| i.map_or(-1, |i| i as i32).to_le_bytes();
    for (i, (p, n)) in points.positions.iter().zip(&points.normals).enumerate() {
        let label = labels.get(i).copied().flatten();
        for v in p.to_array().into_iter().chain(n.to_array()) {
            bytes.extend(v.to_le_bytes());
        }
        bytes.extend(label.map_or(UNLABELLED, |l| crate::base::palette(l.instance)));
        bytes.extend(index(label.map(|l| l.instance)));
        bytes.extend(index(label.map(|l| l.node)));
        bytes.extend(index(label.map(|l| l.component)));
        bytes.push(label.is_some_and(|l| l.resolved) as u8);
    }
    crate::atomic::write(path, &bytes).map_err(|e| InstancesFileError {
        path: path.into(),
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn each_point_carries_its_instance_node_and_component() {
        let points = SurfacePoints::bare(
            (0..4).map(|i| Vec3::new(i as f32, 0.0, 0.5)).collect(),
            0.01,
        );
        let json = r#"{"nodes": [
            {"id": 0, "parent": null, "children": [], "level": "coarse", "also_levels": [],
             "bbox_min": [0,0,0], "bbox_max": [1,0,0.5], "centroid": [0.5,0,0.5],
             "point_count": 2, "points": [0, 1]},
            {"id": 1, "parent": null, "children": [], "level": "coarse", "also_levels": [],
             "bbox_min": [2,0,0], "bbox_max": [2,0,0.5], "centroid": [2,0,0.5],
             "point_count": 1, "points": [2]}],
            "roots": [0, 1], "components": [[0], [1]], "settings": {}}"#;
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join("tree.json"), json).unwrap();
        let tree = crate::tree::read_tree(&tmp.path().join("tree.json"), 4).unwrap();
        let answer = [
            ComponentAnswer {
                roots: vec![0],
                resolved: true,
                nodes: vec![0],
            },
            ComponentAnswer {
                roots: vec![1],
                resolved: false,
                nodes: vec![1],
            },
        ];
        let labels = point_labels(4, &tree, &answer);
        let one = |instance, node, component, resolved| {
            Some(PointLabel {
                instance,
                node,
                component,
                resolved,
            })
        };
        assert_eq!(
            labels,
            [
                one(0, 0, 0, true),
                one(0, 0, 0, true),
                one(1, 1, 1, false),
                None
            ]
        );
        let path = tmp.path().join("instances.ply");
        write_labelled_ply(&path, &points, &labels).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let end = b"end_header\n";
        let body = bytes.windows(end.len()).position(|w| w == end).unwrap() + end.len();
        let header = std::str::from_utf8(&bytes[..body]).unwrap();
        assert!(header.contains("element vertex 4\n"), "{header}");
        // 6 floats, 3 colour bytes, 3 ints, 1 byte per point
        let row = 6 * 4 + 3 + 3 * 4 + 1;
        assert_eq!(bytes.len() - body, 4 * row);
        let int_at = |point: usize, k: usize| {
            let at = body + point * row + 6 * 4 + 3 + 4 * k;
            i32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
        };
        assert_eq!([int_at(2, 0), int_at(2, 1), int_at(2, 2)], [1, 1, 1]);
        assert_eq!([int_at(3, 0), int_at(3, 1), int_at(3, 2)], [-1, -1, -1]);
        let x2 = f32::from_le_bytes(
            bytes[body + 2 * row..body + 2 * row + 4]
                .try_into()
                .unwrap(),
        );
        assert_eq!(x2, 2.0);
        assert_eq!(bytes[body + row - 1], 1, "point 0 resolved");
        assert_eq!(bytes[body + 3 * row - 1], 0, "point 2 a passive guess");
        assert_eq!(
            &bytes[body + 3 * row + 24..body + 3 * row + 27],
            &UNLABELLED
        );
    }
}
