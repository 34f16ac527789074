//! The answer in the formats a robotics stack reads, written by `update` beside
//! instances.json: `RUN/instances.ply` (the run's points labelled with the answer,
//! `identify::labelled_ply`) and `RUN/meshes/instance_K.obj` (a mesh per instance where the
//! object is after the interaction, `identify::instance_mesh`). The answer is Table II's
//! `ingrid` set (`identify::answer`).

use std::path::Path;

use super::update_stage::RunState;
use super::{StageError, run_error};
use crate::artifact;
use crate::field::points::POINTS_ALPHA;
use crate::identify::Identification;
use crate::identify::instance_mesh::{answer_motions, instance_meshes, voxel_shares};
use crate::identify::labelled_ply::{PointLabel, point_labels, write_labelled_ply};

/// Writes RUN/instances.ply and RUN/meshes/ for `id` (the caller records them in
/// provenance.json, with the update's other artifacts).
pub(super) fn write_answer_files(
    run: &Path,
    state: &RunState,
    id: &Identification,
) -> Result<(), StageError> {
    let answer = crate::identify::answer(&state.tree, id);
    let labels = point_labels(
        state.points.positions.len(),
        &id.extended_tree(&state.tree),
        &answer,
    );
    let ply = run.join(artifact::INSTANCES_PLY);
    write_labelled_ply(&ply, &state.points, &labels).map_err(|e| run_error(&e.path, e.message))?;
    let motions = answer_motions(&state.tree, id, &answer);
    write_meshes(run, state, &labels, &motions)
}

/// RUN/meshes/instance_K.obj, K the instance's index in instances.ply; written to a staging
/// folder and moved into place whole, as RUN/report/ is.
fn write_meshes(
    run: &Path,
    state: &RunState,
    labels: &[Option<PointLabel>],
    motions: &[glam::Mat4],
) -> Result<(), StageError> {
    let field = &state.field;
    let shares = voxel_shares(
        &field.geometry,
        field.shift,
        POINTS_ALPHA,
        &state.points,
        labels,
    );
    let meshes = instance_meshes(&field.geometry, field.shift, POINTS_ALPHA, &shares, motions);
    let writer = crate::data::DatasetWriter::replace_own(&run.join(artifact::MESHES))?;
    for (k, mesh) in meshes.iter().enumerate() {
        let label = labels.iter().flatten().find(|l| l.instance == k);
        let comment = format!(
            "ingrid instance {k}: node {}, component {}, {}\n\
             metres, world frame after the interaction (+Z up, the table at z = 0)\n\
             surface nets at alpha {POINTS_ALPHA} of the run's field, moved by the instance's \
             new_from_old\n{} vertices, {} triangles",
            label.map_or("-".into(), |l| l.node.to_string()),
            label.map_or("-".into(), |l| l.component.to_string()),
            match label.map(|l| l.resolved) {
                Some(true) => "resolved by interaction",
                _ => "a passive guess",
            },
            mesh.positions.len(),
            mesh.triangles.len()
        );
        writer.write_bytes(
            &format!("instance_{k}.obj"),
            mesh.to_obj(&comment).as_bytes(),
        )?;
    }
    writer.finish()?;
    Ok(())
}
