//! `RUN/tree.json`: the tree, with the clustering that produced it (see docs/run-folder.md).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::Tree;
use crate::cluster::{ClusterSettings, LevelClusters};

#[derive(Debug, thiserror::Error)]
#[error("{}: {field}: {message}", path.display())]
pub struct TreeFileError {
    pub path: PathBuf,
    pub field: String,
    pub message: String,
}

/// tree.json's `clustering`: how each level clustered, with which settings, from which points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Clustering {
    /// The points file of the run the node indices refer to.
    pub points_file: String,
    pub point_count: usize,
    pub settings: ClusterSettings,
    pub levels: Vec<LevelRecord>,
}

/// One level's clustering, as tree.json records it (`LevelClusters` without the labels).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevelRecord {
    pub level: String,
    pub clusters: usize,
    pub noise_points: usize,
    /// How many points HDBSCAN itself saw.
    pub sampled_points: usize,
    pub seconds: f64,
    /// Why the level gave no clusters, when it gave none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl Clustering {
    pub fn new(
        points_file: &str,
        point_count: usize,
        settings: ClusterSettings,
        levels: &[LevelClusters],
    ) -> Self {
        let levels = levels
            .iter()
            .map(|l| LevelRecord {
                level: l.level.to_string(),
                clusters: l.clusters,
                noise_points: l.noise_points,
                sampled_points: l.sampled_points,
                seconds: l.seconds,
                note: l.note.clone(),
            })
            .collect();
        Self {
            points_file: points_file.into(),
            point_count,
            settings,
            levels,
        }
    }
}

#[derive(Serialize, Deserialize)]
struct TreeJson {
    #[serde(flatten)]
    tree: Tree,
    /// Absent from trees that other programs write.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    clustering: Option<Clustering>,
}

/// Writes `tree` and `clustering` to `path` atomically (temporary file, then rename).
pub fn write_tree(
    path: &Path,
    tree: &Tree,
    clustering: Option<Clustering>,
) -> Result<(), TreeFileError> {
    let fail = |field: &str, e: String| TreeFileError {
        path: path.into(),
        field: field.into(),
        message: e,
    };
    let json = TreeJson {
        tree: tree.clone(),
        clustering,
    };
    let text = serde_json::to_string_pretty(&json).map_err(|e| fail("(json)", e.to_string()))?;
    crate::atomic::write(path, text.as_bytes()).map_err(|e| fail("(file)", e.to_string()))
}

/// Reads a tree.json and checks that its ids, parents, children and roots agree and that its
/// point indices are below `point_count` (the size of the points file it refers to).
pub fn read_tree(path: &Path, point_count: usize) -> Result<Tree, TreeFileError> {
    let fail = |field: String, message: String| TreeFileError {
        path: path.into(),
        field,
        message,
    };
    let text =
        crate::input::read_to_string(path).map_err(|e| fail("(file)".into(), e.to_string()))?;
    let json: TreeJson =
        crate::input::parse_json(&text).map_err(|e| fail("(json)".into(), e.to_string()))?;
    let tree = json.tree;
    let n = tree.nodes.len();
    for (i, node) in tree.nodes.iter().enumerate() {
        let field = |k: &str| format!("nodes[{i}].{k}");
        if node.id != i {
            return Err(fail(field("id"), format!("{} but it is node {i}", node.id)));
        }
        if let Some(p) = node.parent
            && (p >= n || !tree.nodes[p].children.contains(&i))
        {
            return Err(fail(
                field("parent"),
                format!("{p} does not list it as a child"),
            ));
        }
        // parents come before their children, so the links cannot form a cycle
        if let Some(p) = node.parent.filter(|&p| p >= i) {
            return Err(fail(
                field("parent"),
                format!("{p} is not an earlier node (parents come before their children)"),
            ));
        }
        let levels = crate::base::LEVELS;
        let named = std::iter::once(("level", &node.level))
            .chain(node.also_levels.iter().map(|l| ("also_levels", l)));
        if let Some((key, l)) = named
            .into_iter()
            .find(|(_, l)| !levels.contains(&l.as_str()))
        {
            return Err(fail(
                field(key),
                format!("`{l}` is not a mask level ({})", levels.join(", ")),
            ));
        }
        if node.points.is_empty() {
            return Err(fail(field("points"), "empty: a node needs points".into()));
        }
        if node.points.windows(2).any(|w| w[0] >= w[1]) {
            return Err(fail(field("points"), "not strictly ascending".into()));
        }
        if let Some(p) = node.parent
            && p < i
            && let Some(&q) = node
                .points
                .iter()
                .find(|q| tree.nodes[p].points.binary_search(q).is_err())
        {
            return Err(fail(
                field("points"),
                format!("point {q} is not one of its parent {p}'s"),
            ));
        }
        if let Some(&c) = node
            .children
            .iter()
            .find(|&&c| c >= n || tree.nodes[c].parent != Some(i))
        {
            return Err(fail(field("children"), format!("{c} is not a child of it")));
        }
        if let Some(&p) = node.points.iter().find(|&&p| p as usize >= point_count) {
            let message = format!("point {p}, but the points file holds {point_count}");
            return Err(fail(field("points"), message));
        }
    }
    if let Some(&r) = tree
        .roots
        .iter()
        .find(|&&r| r >= n || tree.nodes[r].parent.is_some())
    {
        return Err(fail("roots".into(), format!("{r} is not a root")));
    }
    for (k, component) in tree.components.iter().enumerate() {
        if let Some(&r) = component.iter().find(|r| !tree.roots.contains(r)) {
            return Err(fail(
                format!("components[{k}]"),
                format!("{r} is not a root"),
            ));
        }
    }
    Ok(tree)
}
