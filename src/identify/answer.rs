//! INGRID's answer per connected component. A component that an interaction resolved (a split
//! was accepted in it, or one of its instances moved as an executed action moved something:
//! within `EXECUTED_MATCH_M` of an executed displacement) keeps the identified instances; one
//! that no interaction has touched yet is still one unsplit root per object group, so it
//! takes the best passive grouping of its subtree instead, chosen without ground truth: the
//! mid level's nodes, the level the paper found best, or the root where the subtree has
//! none (the report says which components are which).

use serde::{Deserialize, Serialize};

use super::Identification;
use crate::tree::Tree;

/// The passive level a component untouched by interaction falls back to.
pub const PASSIVE_LEVEL: &str = "mid";

/// An instance's motion within this of an executed displacement is that action's doing (a
/// motion of a few millimetres elsewhere is the new views' noise, not an interaction).
pub const EXECUTED_MATCH_M: f32 = 0.05;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComponentAnswer {
    /// The component's roots (tree.json's `components` entry).
    pub roots: Vec<usize>,
    /// Resolved by interaction; otherwise a passive guess.
    pub resolved: bool,
    /// The nodes taken as its instances (ids of the tree extended by the identification).
    pub nodes: Vec<usize>,
}

/// The topmost nodes of `level` in the subtree of `root` (the root itself when it is one).
fn topmost_of_level(tree: &Tree, root: usize, level: &str) -> Vec<usize> {
    let is_level = |n: usize| {
        let n = &tree.nodes[n];
        n.level == level || n.also_levels.iter().any(|l| l == level)
    };
    let (mut out, mut stack) = (Vec::new(), vec![root]);
    while let Some(n) = stack.pop() {
        if is_level(n) {
            out.push(n);
        } else {
            stack.extend(tree.nodes[n].children.iter().rev());
        }
    }
    out.sort_unstable();
    out
}

/// The answer of every component of `tree` (tree.json's, not extended) given `id`.
pub fn answer(tree: &Tree, id: &Identification) -> Vec<ComponentAnswer> {
    let extended = id.extended_tree(tree);
    tree.components
        .iter()
        .map(|roots| {
            let mine: Vec<&super::Instance> = id
                .instances
                .iter()
                .filter(|i| roots.contains(&extended.root_of(i.node)))
                .collect();
            let acted = |i: &super::Instance| {
                let t = i.new_from_old.w_axis.truncate();
                i.moved()
                    && id
                        .executed
                        .iter()
                        .any(|d| (t - *d).length() <= EXECUTED_MATCH_M)
            };
            // a mask split is no interaction: its parts answer for the instance they came from
            let resolved = mine
                .iter()
                .any(|i| acted(i) || !roots.contains(&id.identified_node(tree, i.node)));
            let nodes = if resolved {
                mine.iter().map(|i| i.node).collect()
            } else {
                roots
                    .iter()
                    .flat_map(|&r| {
                        let passive = topmost_of_level(tree, r, PASSIVE_LEVEL);
                        if passive.is_empty() { vec![r] } else { passive }
                    })
                    .collect()
            };
            ComponentAnswer {
                roots: roots.clone(),
                resolved,
                nodes,
            }
        })
        .collect()
}
