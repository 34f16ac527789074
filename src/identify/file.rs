//! `RUN/instances.json`: the identified instances (tree node, 4x4 `new_from_old` rows, error),
//! the split history and the settings. Read back by `update` resumes and by the inspector.

use std::path::Path;

use glam::Mat4;
use serde::{Deserialize, Serialize};

use super::{Identification, IdentifySettings, Instance, SplitStep};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct InstanceJson {
    pub node: usize,
    /// Row-major 4x4 mapping the node's points before the interaction to after it (metres).
    pub transform: [[f32; 4]; 4],
    pub translation_m: [f32; 3],
    pub rotation_deg: f32,
    pub moved: bool,
    pub error_px: f32,
    pub forward_px: f32,
    pub backward_px: f32,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct InstancesFile {
    pub instances: Vec<InstanceJson>,
    pub history: Vec<SplitStep>,
    pub converged: bool,
    pub chamfer_px: f32,
    /// Frame indices of the new views used.
    pub views: Vec<usize>,
    pub data: String,
    pub seconds: f64,
    pub settings: IdentifySettings,
    pub objective: String,
    /// Nodes the splits added to tree.json's (ids on from its last): a node's points that
    /// none of its children hold, or the points the new views show moved or in place.
    #[serde(default)]
    pub added_nodes: Vec<crate::tree::Node>,
    /// The instances that the training views' mid masks split, each with the new nodes of
    /// its parts; `null` where no before-dataset's masks were asked.
    #[serde(default)]
    pub mask_splits: Option<Vec<super::mask_split::MaskSplit>>,
    /// The instances that the same masks show as one object, joined into a new node with the
    /// motion that explains the new views best; `null` where no masks were asked.
    #[serde(default)]
    pub mask_joins: Option<Vec<super::mask_join::MaskJoin>>,
}

pub const OBJECTIVE: &str = "per view: mean distance (pixels at settings.image_size, capped at \
    cap_px) from each instance point's projection to the nearest foreground pixel of the new \
    masks, plus the mean distance from each foreground pixel to the nearest projected point; \
    averaged over views. An instance's error_px is the mean of the distances charged to it.";

fn rows(m: &Mat4) -> [[f32; 4]; 4] {
    let c = m.to_cols_array_2d();
    std::array::from_fn(|r| std::array::from_fn(|k| c[k][r]))
}

impl InstanceJson {
    pub fn of(i: &Instance) -> Self {
        let (_, r, t) = i.new_from_old.to_scale_rotation_translation();
        Self {
            node: i.node,
            transform: rows(&i.new_from_old),
            translation_m: t.to_array(),
            rotation_deg: r.to_axis_angle().1.to_degrees(),
            moved: i.moved(),
            error_px: i.error_px,
            forward_px: i.forward_px,
            backward_px: i.backward_px,
        }
    }

    pub fn new_from_old(&self) -> Mat4 {
        let r = &self.transform;
        Mat4::from_cols_array_2d(&std::array::from_fn(|c| std::array::from_fn(|k| r[k][c])))
    }
}

impl InstancesFile {
    pub fn of(id: &Identification, data: &Path) -> Self {
        Self {
            instances: id.instances.iter().map(InstanceJson::of).collect(),
            history: id.history.clone(),
            converged: id.converged,
            chamfer_px: id.chamfer_px,
            views: id.views.clone(),
            data: data.display().to_string(),
            seconds: id.seconds,
            settings: id.settings,
            objective: OBJECTIVE.into(),
            added_nodes: id.added_nodes.clone(),
            mask_splits: id.mask_splits.clone(),
            mask_joins: id.mask_joins.clone(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct InstancesFileError {
    pub path: std::path::PathBuf,
    pub message: String,
}

pub fn write_instances(path: &Path, f: &InstancesFile) -> Result<(), InstancesFileError> {
    crate::atomic::write_json(path, f).map_err(|e| InstancesFileError {
        path: path.into(),
        message: e.to_string(),
    })
}

/// Reads instances.json and checks each node against a tree of `nodes` nodes and the nodes
/// the file adds.
pub fn read_instances(path: &Path, nodes: usize) -> Result<InstancesFile, InstancesFileError> {
    let fail = |message: String| InstancesFileError {
        path: path.into(),
        message,
    };
    let f: InstancesFile = crate::input::read_json(path).map_err(|e| fail(e.to_string()))?;
    for (k, n) in f.added_nodes.iter().enumerate() {
        if n.id != nodes + k {
            return Err(fail(format!(
                "added_nodes[{k}].id: {} where {} follows tree.json's {nodes} nodes",
                n.id,
                nodes + k
            )));
        }
        if n.parent.is_none_or(|p| p >= n.id) || n.points.is_empty() {
            return Err(fail(format!(
                "added_nodes[{k}]: needs a parent among the earlier nodes and at least one point"
            )));
        }
    }
    let nodes = nodes + f.added_nodes.len();
    if let Some((k, i)) = f
        .instances
        .iter()
        .enumerate()
        .find(|(_, i)| i.node >= nodes)
    {
        return Err(fail(format!(
            "instances[{k}].node: {} is not a node of tree.json or added_nodes ({nodes} nodes)",
            i.node
        )));
    }
    Ok(f)
}
