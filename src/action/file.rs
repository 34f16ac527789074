//! `RUN/actions.json` read back for `execute`: the plan as `plan` wrote it, checked against
//! itself and against the run's tree, so that a hand-edited or truncated plan is refused with
//! the field that is wrong instead of making `execute` fall back to some other action.

use std::path::{Path, PathBuf};

use super::ActionPlan;
use crate::tree::Tree;

#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct ActionPlanFileError {
    pub path: PathBuf,
    pub message: String,
    /// What the user can do about it (`plan` first, where the file cannot be read at all).
    pub remedy: Option<crate::base::Remedy>,
}

/// Reads and checks actions.json against `tree` (`ActionPlan::problem`).
pub fn read_action_plan(path: &Path, tree: &Tree) -> Result<ActionPlan, ActionPlanFileError> {
    let fail = |message: String| ActionPlanFileError {
        path: path.into(),
        message,
        remedy: None,
    };
    let text = crate::input::read_to_string(path).map_err(|e| ActionPlanFileError {
        remedy: Some(crate::base::Remedy::RunFirst(crate::base::Maker::Plan)),
        ..fail(format!("cannot read ({e})"))
    })?;
    let plan: ActionPlan = crate::input::parse_json(&text).map_err(|e| fail(e.to_string()))?;
    match plan.problem(tree) {
        Some((field, message)) => Err(fail(format!("{field}: {message}"))),
        None => Ok(plan),
    }
}

impl ActionPlan {
    /// The displacement of moving `distance_m` along `direction_deg` in the table plane.
    pub fn displacement(direction_deg: f32, distance_m: f32) -> [f64; 3] {
        let a = f64::from(direction_deg).to_radians();
        let d = f64::from(distance_m);
        [d * a.cos(), d * a.sin(), 0.0]
    }

    /// The first field that does not hold what `plan` writes there, as (field, message): the
    /// sweep's arrays (finite, one table of directions x distances per leaf, leaves and
    /// carried nodes of `tree`) and every component's choice (roots of `tree`; where feasible,
    /// a node of `tree`, one of the swept directions and distances, a displacement that is
    /// that move).
    pub fn problem(&self, tree: &Tree) -> Option<(String, String)> {
        let bad = |field: String, message: &str| Some((field, message.to_string()));
        let nodes = tree.nodes.len();
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        for (key, v) in [
            ("directions_deg", &self.directions_deg[..]),
            ("distances_m", &self.distances_m[..]),
            ("workspace_min", &self.workspace_min[..]),
            ("workspace_max", &self.workspace_max[..]),
        ] {
            if !finite(v) {
                return bad(key.into(), "not all finite");
            }
        }
        if self.leaves.len() != self.q_table.len() {
            return bad("q_table".into(), "needs one table per entry of `leaves`");
        }
        if let Some(k) = self.leaves.iter().position(|&n| n >= nodes) {
            return bad(format!("leaves[{k}]"), "not a node of tree.json");
        }
        let (dirs, dists) = (self.directions_deg.len(), self.distances_m.len());
        if let Some(k) = self
            .q_table
            .iter()
            .position(|t| t.len() != dirs || t.iter().any(|row| row.len() != dists))
        {
            return bad(
                format!("q_table[{k}]"),
                "needs one row per direction of one entry per distance",
            );
        }
        if !self.carried.is_empty() && self.carried.len() != self.leaves.len() {
            return bad("carried".into(), "needs one list per entry of `leaves`");
        }
        if let Some(k) = self
            .carried
            .iter()
            .position(|c| c.iter().any(|&n| n >= nodes))
        {
            return bad(format!("carried[{k}]"), "not nodes of tree.json");
        }
        for (k, c) in self.components.iter().enumerate() {
            let field = |key: &str| format!("components[{k}].{key}");
            if let Some(r) = c.roots.iter().find(|r| !tree.roots.contains(r)) {
                return Some((field("roots"), format!("{r} is not a root of tree.json")));
            }
            if !c.feasible {
                continue;
            }
            if c.node.is_none_or(|n| n >= nodes) {
                return bad(field("node"), "not a node of tree.json");
            }
            let Some(direction) = c.direction_deg.filter(|d| self.directions_deg.contains(d))
            else {
                return bad(field("direction_deg"), "not one of directions_deg");
            };
            let Some(distance) = c.distance_m.filter(|d| self.distances_m.contains(d)) else {
                return bad(field("distance_m"), "not one of distances_m");
            };
            let expected = Self::displacement(direction, distance);
            let agrees = c.displacement.is_some_and(|g| {
                g.iter()
                    .zip(expected)
                    .all(|(&g, e)| (f64::from(g) - e).abs() < 1e-4)
            });
            if !agrees {
                return bad(
                    field("displacement"),
                    "not equal to distance_m along direction_deg",
                );
            }
        }
        None
    }

    /// The nodes that move with target `node` (`carried`; none for a node that is not a
    /// target, such as a part's parent tried as a fallback, whose subtree holds them).
    pub fn carried_with(&self, node: usize) -> Vec<usize> {
        self.leaves
            .iter()
            .position(|&n| n == node)
            .and_then(|k| self.carried.get(k))
            .cloned()
            .unwrap_or_default()
    }
}
