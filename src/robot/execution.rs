//! `RUN/execution.json`: what `execute` planned and did, one entry per connected component
//! acted on (`actions`), every action tried and why it failed (`fallbacks`), and the first
//! executed action's fields at the top level (as when an interaction was one action). Written
//! by `pipeline::run_execute_stage`, read back by `update`, the report and the CLI.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The grasp of an executed action (world, metres; orientation as a quaternion x, y, z, w).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GraspRecord {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub width: f64,
    pub score: f64,
    pub grasps_tried: usize,
}

/// What one action moved and how (an entry of `actions` that was planned).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Move {
    /// The target (tree node id).
    pub node: usize,
    pub direction_deg: f32,
    pub distance_m: f32,
    /// [dx, dy, 0], metres.
    pub displacement: [f64; 3],
    /// The action's value in actions.json.
    pub q: f32,
    /// Absent in files of one action written before grasps were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grasp: Option<GraspRecord>,
    #[serde(default)]
    pub planning_seconds: f64,
    #[serde(default)]
    pub path_length_rad: f64,
    /// Of the trajectory, simulated seconds.
    #[serde(default)]
    pub duration_s: f64,
    #[serde(default)]
    pub tracking_error_max_rad: f64,
    #[serde(default)]
    pub tracking_error_rms_rad: f64,
    /// The simulated objects the grasp held (scene ids), with `--scene` only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub moved_object_ids: Option<Vec<u16>>,
}

/// An action tried and given up, with why.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TriedAction {
    pub node: usize,
    pub direction_deg: f32,
    pub distance_m: f32,
    pub q: f32,
    pub failure: String,
}

/// One connected component's entry of `actions`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ComponentExecution {
    pub success: bool,
    /// The component's roots (tree node ids).
    #[serde(default)]
    pub roots: Vec<usize>,
    /// The actions tried before this one, or before giving up.
    #[serde(default)]
    pub fallbacks: Vec<TriedAction>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
    /// The action planned (absent where none was).
    #[serde(flatten)]
    pub planned: Option<Move>,
}

/// The arm's settings of the execution.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExecutionSettings {
    pub lift_m: f64,
    pub approach_m: f64,
    pub speed: f64,
    pub dt_s: f64,
}

/// `RUN/execution.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExecutionFile {
    /// Whether at least one action was executed.
    pub success: bool,
    /// The arm's base (world, metres) and its heading about +Z from facing +x (degrees;
    /// `robot::RobotBase`).
    pub robot_base: [f64; 3],
    #[serde(default)]
    pub robot_base_yaw_deg: f64,
    pub settings: ExecutionSettings,
    /// Every action tried and given up, over all components.
    #[serde(default)]
    pub fallbacks: Vec<TriedAction>,
    #[serde(default)]
    pub actions: Vec<ComponentExecution>,
    /// Every executed displacement, in order.
    #[serde(default)]
    pub displacements: Vec<[f64; 3]>,
    /// Why nothing was executed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
    /// The changed scene (`--scene`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub after_scene: Option<String>,
    /// The after-dataset rendered from it (`--out`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub after_dataset: Option<String>,
    /// The first executed action.
    #[serde(flatten)]
    pub first: Option<Move>,
}

impl ExecutionFile {
    /// The executed moves: the successful entries of `actions`, else (files of one action)
    /// the top-level one.
    pub fn moves(&self) -> Vec<&Move> {
        let executed: Vec<&Move> = self
            .actions
            .iter()
            .filter(|a| a.success)
            .filter_map(|a| a.planned.as_ref())
            .collect();
        if executed.is_empty() && self.success {
            return self.first.iter().collect();
        }
        executed
    }
}

#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct ExecutionFileError {
    pub path: PathBuf,
    pub message: String,
}

/// Reads execution.json; a successful execution must say what it moved.
pub fn read_execution(path: &Path) -> Result<ExecutionFile, ExecutionFileError> {
    let fail = |message: String| ExecutionFileError {
        path: path.into(),
        message,
    };
    let file: ExecutionFile = crate::input::read_json(path).map_err(|e| fail(e.to_string()))?;
    if let Some(k) = file
        .actions
        .iter()
        .position(|a| a.success && a.planned.is_none())
    {
        return Err(fail(format!(
            "actions[{k}]: a successful action needs node, direction_deg, distance_m, \
             displacement and q"
        )));
    }
    if file.success && file.moves().is_empty() {
        return Err(fail(
            "success is true but no action says what it moved".into(),
        ));
    }
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ONE_MOVE: &str = r#"{"success": true, "robot_base": [-0.5, 0, 0],
        "settings": {"lift_m": 0.2, "approach_m": 0.1, "speed": 0.5, "dt_s": 0.01},
        "node": 3, "direction_deg": 240.0, "distance_m": 0.2, "displacement": [-0.1, -0.17, 0],
        "q": 12.5"#;

    fn parse(text: &str) -> Result<ExecutionFile, ExecutionFileError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("execution.json");
        std::fs::write(&path, text).unwrap();
        read_execution(&path)
    }

    #[test]
    fn a_file_of_one_action_reads_as_its_move() {
        let f = parse(&format!("{ONE_MOVE}}}")).unwrap();
        let moves = f.moves();
        assert_eq!(moves.len(), 1);
        assert_eq!((moves[0].node, moves[0].displacement[0]), (3, -0.1));
        assert!(moves[0].grasp.is_none());
    }

    #[test]
    fn failed_components_are_skipped_and_a_success_without_a_move_is_refused() {
        let with_actions = format!(
            r#"{ONE_MOVE}, "actions": [{{"success": false, "roots": [0], "failure": "no grasp"}},
            {{"success": true, "roots": [2], "node": 5, "direction_deg": 0.0, "distance_m": 0.1,
              "displacement": [0.1, 0, 0], "q": 3.0}}]}}"#
        );
        let f = parse(&with_actions).unwrap();
        assert_eq!(f.moves().iter().map(|m| m.node).collect::<Vec<_>>(), [5]);
        let nothing = r#"{"success": true, "robot_base": [0, 0, 0],
            "settings": {"lift_m": 0.2, "approach_m": 0.1, "speed": 0.5, "dt_s": 0.01}}"#;
        assert!(
            parse(nothing)
                .unwrap_err()
                .message
                .contains("no action says")
        );
        let unnamed = format!(r#"{ONE_MOVE}, "actions": [{{"success": true, "roots": [0]}}]}}"#);
        assert!(
            parse(&unnamed)
                .unwrap_err()
                .message
                .starts_with("actions[0]")
        );
        let wrong = format!(r#"{ONE_MOVE}, "displacements": [[1, 2]]}}"#);
        assert!(
            parse(&wrong)
                .unwrap_err()
                .message
                .starts_with("displacements[0]")
        );
    }
}
