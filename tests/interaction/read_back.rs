//! Every artifact of the main test's run, read back through `Run`.

use super::*;

/// Every artifact of a run that has been through fit .. eval passes its provenance check and
/// reads back through `Run`'s typed readers, consistent with one another.
pub(super) fn every_artifact_reads_back_typed(dir: &Path) {
    use ingrid::pipeline::{Run, VisibilityFile};
    let run = Run::at(dir);
    assert!(run.fit().unwrap().report.iters > 0);
    let field = run.field().unwrap();
    let made = [
        "points.safetensors",
        "tree.json",
        "visibility.safetensors",
        "actions.json",
    ];
    run.check(&made).unwrap();
    let points = run.points().unwrap();
    let tree = run.tree(points.positions.len()).unwrap();
    assert!(
        tree.nodes
            .iter()
            .all(|n| n.points.len() <= points.positions.len())
    );
    let visibility = run.visibility().unwrap();
    assert_eq!(visibility.grid, field.geometry.grid);
    match run.visibility_summary().unwrap() {
        VisibilityFile::Computed(s) => assert!(s.rays > 0 && !s.data.is_empty(), "{s:?}"),
        other => panic!("{other:?}"),
    }
    let plan = run.actions(&tree).unwrap();
    assert!(!plan.components.is_empty());
    assert!(run.execution().unwrap().success);
    let instances = run.instances(&tree).unwrap();
    assert!(!instances.instances.is_empty());
    let update = run.update_summary().unwrap();
    assert_eq!(update.views.len(), 2);
    let eval = run.eval().unwrap();
    assert_eq!(eval.table1.len(), 3);
    let provenance = run.provenance().unwrap();
    for made in [
        "points.safetensors",
        "tree.json",
        "actions.json",
        "instances.json",
    ] {
        assert!(provenance.contains_key(made), "{made}: {provenance:?}");
    }
    assert!(Run::at(dir.join("missing")).fit().is_err());
}
