//! The instance candidate tree (paper IV-A): the clusters of all levels, sorted by the volume
//! of their bounding boxes, largest first, each becomes a duplicate of an existing node
//! (IoU above `duplicate_iou`), a child of the smallest node that contains it (containment
//! above `containment`), or a new root. IoU and containment are measured on the clusters'
//! points voxelised at `cell_voxels` field voxels. A child keeps only the points it shares
//! with its parent, so every node's points are a subset of its parent's. See docs/tree.md.

pub mod build;
mod file;

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use build::build_tree;
pub use file::{Clustering, LevelRecord, TreeFileError, read_tree, write_tree};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TreeSettings {
    /// A cluster whose cell IoU with a node exceeds this is that node again.
    pub duplicate_iou: f32,
    /// A cluster with at least this fraction of its cells inside a node is its child.
    pub containment: f32,
    /// Edge of the cells IoU and containment are measured on, in field voxels.
    pub cell_voxels: u32,
    /// Children smaller than this (after keeping only the parent's points) are dropped.
    pub min_points: usize,
    /// Roots whose cells are at most this many cells apart touch (one connected component).
    pub touch_cells: u32,
}

impl Default for TreeSettings {
    fn default() -> Self {
        Self {
            duplicate_iou: 0.9,
            containment: 0.8,
            cell_voxels: 2,
            min_points: 40,
            touch_cells: 1,
        }
    }
}

impl TreeSettings {
    /// Why these settings cannot build a tree, if they cannot.
    pub fn problem(&self) -> Option<String> {
        let unit = |v: f32| v > 0.0 && v <= 1.0;
        if !unit(self.duplicate_iou) || !unit(self.containment) {
            return Some(format!(
                "duplicate_iou {} and containment {} must lie in (0, 1]",
                self.duplicate_iou, self.containment
            ));
        }
        (self.cell_voxels == 0).then(|| "cell_voxels must be at least 1".to_string())
    }
}

/// One candidate instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Node {
    pub id: usize,
    pub parent: Option<usize>,
    pub children: Vec<usize>,
    /// The level whose cluster created the node.
    pub level: String,
    /// Levels whose clusters were duplicates of this node.
    pub also_levels: Vec<String>,
    pub bbox_min: [f32; 3],
    pub bbox_max: [f32; 3],
    pub centroid: [f32; 3],
    pub point_count: usize,
    /// Indices into RUN/points.safetensors, ascending.
    pub points: Vec<u32>,
    /// Absent for the clusters' nodes; for a node that identification added (in
    /// instances.json's `added_nodes`), how it was made from its parent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<String>,
}

impl Node {
    pub fn is_leaf(&self) -> bool {
        self.children.is_empty()
    }

    pub fn bbox(&self) -> (Vec3, Vec3) {
        (Vec3::from(self.bbox_min), Vec3::from(self.bbox_max))
    }
}

/// The tree of `RUN/tree.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    pub nodes: Vec<Node>,
    pub roots: Vec<usize>,
    /// Groups of roots that touch each other (ids of roots), one per connected component.
    pub components: Vec<Vec<usize>>,
    pub settings: TreeSettings,
}

impl Tree {
    pub fn leaves(&self) -> impl Iterator<Item = &Node> {
        self.nodes.iter().filter(|n| n.is_leaf())
    }

    /// The points of `nodes`, each once, ascending.
    pub fn points_of(&self, nodes: impl IntoIterator<Item = usize>) -> Vec<u32> {
        let mut points: Vec<u32> = nodes
            .into_iter()
            .flat_map(|n| self.nodes[n].points.iter().copied())
            .collect();
        points.sort_unstable();
        points.dedup();
        points
    }

    /// The root above `node` (parents come before their children, so the walk ends).
    pub fn root_of(&self, mut node: usize) -> usize {
        for _ in 0..self.nodes.len() {
            match self.nodes[node].parent {
                Some(p) if p < node => node = p,
                _ => break,
            }
        }
        node
    }

    /// The tree as indented text, one node per line.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let mut stack: Vec<(usize, usize)> = self.roots.iter().rev().map(|&r| (r, 0)).collect();
        while let Some((id, depth)) = stack.pop() {
            let n = &self.nodes[id];
            let (min, max) = n.bbox();
            let size = (max - min) * 100.0;
            out.push_str(&format!(
                "{:indent$}#{} {} {} points, box {:.1} x {:.1} x {:.1} cm at ({:.3}, {:.3}, {:.3}){}\n",
                "",
                n.id,
                n.level,
                n.point_count,
                size.x,
                size.y,
                size.z,
                n.centroid[0],
                n.centroid[1],
                n.centroid[2],
                if n.also_levels.is_empty() {
                    String::new()
                } else {
                    format!(" (also {})", n.also_levels.join(", "))
                },
                indent = 2 * depth
            ));
            stack.extend(n.children.iter().rev().map(|&c| (c, depth + 1)));
        }
        out
    }
}

#[cfg(test)]
mod tests;
