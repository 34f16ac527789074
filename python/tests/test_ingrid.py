"""The Python package on a tiny rendered scene: a fit and the stages after it write the same
run folder as the command line, `Run` reads it back, and bad input raises IngridError naming
the file."""

import json
import pathlib
import shutil
import sys
import threading
import time

import pytest

import ingrid

SCENES = pathlib.Path(__file__).resolve().parents[2] / "assets" / "scenes"


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    root = tmp_path_factory.mktemp("ingrid")
    data, run = root / "data", root / "run"
    ingrid.render(SCENES / "single_mug.json", data, size=64, views=16, eval_views=2,
                  mask_noise=0.0)
    # tests/fit.rs's tiny fit: enough for a surface at 1 cm
    fit = ingrid.fit(data, run, iters=400, voxel=0.01, rays=2048,
                     overrides=["features.pairs_per_level=64", "features.start_fraction=0.3"])
    return data, run, fit


def test_fit_writes_the_run_folder_the_cli_writes(fitted):
    data, run, fit = fitted
    assert fit["iters"] == 400 and fit["eval"]["mask_iou"] > 0.5
    on_disk = json.loads((run / "fit.json").read_text())
    assert on_disk["iters"] == 400
    assert on_disk["data_fingerprint"] == fit["data_fingerprint"]
    assert (run / "field.safetensors").is_file()
    summary = ingrid.check_data(data)
    assert summary["frames_train"] == 16 and summary["frames_eval"] == 2


def test_stages_after_the_fit_and_their_artifacts_read_back(fitted):
    data, run, _ = fitted
    tree = ingrid.tree(run)
    vis = ingrid.visibility(run, data)
    assert vis["rays"] > 0 and 0.0 <= vis["mean_visibility"] <= 1.0
    plan = ingrid.plan(run, data, overrides=["view_size=32"])
    r = ingrid.Run(run)
    assert r.tree()["nodes"] == tree["nodes"]
    assert r.actions()["components"] == plan["components"]
    assert r.visibility()["rays"] == vis["rays"]
    positions, normals = r.points()
    assert positions.shape == normals.shape and positions.shape[0] > 0
    assert positions.shape[1] == 3 and str(positions.dtype) == "float32"
    # the mug stands on the table: its points lie above z = 0, their normals are unit length
    assert positions[:, 2].min() > -0.02
    assert abs(float((normals ** 2).sum(axis=1).mean()) - 1.0) < 0.05
    r.check("tree.json", "actions.json")
    assert "actions.json" in r.provenance()
    assert r.path == run


def test_an_interaction_through_python(fitted, tmp_path):
    """execute in the simulated world, update from its new views, evaluate: the Python version
    of the demo's loop after the fit."""
    data, run, _ = fitted
    execution = ingrid.execute(run, scene=SCENES / "single_mug.json", out=tmp_path / "after")
    if not execution["success"]:
        # a 400-step field may offer no reachable grasp: then the record says why, and the
        # update refuses a run whose execution moved nothing
        assert execution["failure"]
        with pytest.raises(ingrid.IngridError):
            ingrid.update(run, tmp_path / "after")
        return
    updated = ingrid.update(run, tmp_path / "after", views=2,
                            overrides=["finetune.iters=5", "finetune.scratch_iters=10"])
    on_disk = ingrid.Run(run).update()
    assert len(updated["update"]["views"]) == 2
    assert on_disk["views"] == updated["update"]["views"]
    assert on_disk["finetuned_nodes"] == updated["update"]["finetuned_nodes"]
    report = ingrid.evaluate(run, tmp_path / "after", views=[2], trials=1,
                             methods=["update"], overrides=["finetune.iters=5"])
    assert report["table1"][0]["method"] == "update"
    # eval.json read back: the same rows; floats within a few ulps (JSON text is parsed
    # without exact rounding)
    on_disk = ingrid.Run(run).eval()["table1"]
    assert len(on_disk) == len(report["table1"])
    for read, returned in zip(on_disk, report["table1"]):
        for key, value in returned.items():
            if isinstance(value, (float, dict)):
                assert read[key] == pytest.approx(value, rel=1e-12), key
            else:
                assert read[key] == value, key


def test_bad_input_raises_ingrid_error_naming_the_file(tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "transforms.json").write_text("{ not json")
    with pytest.raises(ingrid.IngridError, match="transforms.json"):
        ingrid.check_data(bad)
    with pytest.raises(ingrid.IngridError):
        ingrid.Run(tmp_path / "no_run").fit()
    with pytest.raises(ingrid.IngridError, match="iters"):
        ingrid.fit(bad, tmp_path / "run", overrides=["iters=many"])


def test_errors_name_the_python_way_to_put_them_right(fitted, tmp_path):
    """the library's remedies in Python's words, not the command line's"""
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ingrid.IngridError, match=r"run ingrid\.fit\(\) first") as missing:
        ingrid.tree(empty)
    assert "ingrid-gpu" not in str(missing.value)
    data, run, _ = fitted
    with pytest.raises(ingrid.IngridError, match="with overwrite=True") as again:
        ingrid.fit(data, run, iters=5)
    assert "--overwrite" not in str(again.value)


def test_render_field_and_execute_settings(fitted, tmp_path):
    data, run, _ = fitted
    pictures = ingrid.render_field(run, data, tmp_path / "pictures", frames=[0])
    assert pictures["frames"] == [0]
    assert any((tmp_path / "pictures").glob("*.png"))
    with pytest.raises(ingrid.IngridError, match="lift_m"):
        ingrid.execute(run, lift_m=0.0)
    with pytest.raises(ingrid.IngridError, match="robot_base"):
        ingrid.execute(run, robot_base=(0.0, 1.0))
    with pytest.raises(ingrid.IngridError, match="scale"):
        ingrid.import_capture(tmp_path, tmp_path, tmp_path, tmp_path / "imported")
    with pytest.raises(ingrid.IngridError, match="transforms.json"):
        ingrid.import_capture(tmp_path / "none", tmp_path, tmp_path, tmp_path / "imported",
                              metric=True)


def test_interact_runs_the_loop_after_the_fit(fitted, tmp_path):
    data, run, _ = fitted
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    try:
        done = ingrid.interact(copy, data, SCENES / "single_mug.json", tmp_path / "after",
                               eval_views=[2], trials=1, methods=["update"],
                               overrides=["finetune.iters=5", "finetune.scratch_iters=10"])
    except ingrid.IngridError as e:
        # a 400-step field may offer no reachable grasp: the interaction stops there
        assert "nothing was moved" in str(e)
        recorded(copy, tmp_path / "run.rrd", moved=False)
        return
    assert pathlib.Path(done["report"]).is_file()
    assert done["eval"]["table1"][0]["method"] == "update"
    assert ingrid.Run(copy).execution()["success"]
    recorded(copy, tmp_path / "run.rrd", moved=True)


def recorded(run, out, moved):
    """the run as a rerun recording, read back with rerun's own reader"""
    from rerun.chunk import RrdReader

    summary = ingrid.record(run, out)
    assert summary["cameras"] == 16 and summary["points"] > 0
    assert summary["instances"] >= 1 and summary["actions"] >= 1
    store = RrdReader(out).store()
    paths = set(store.schema().entity_paths())
    expected = {"/world/points", "/world/instances", "/world/actions", "/world/robot/base",
                "/world/cameras/train_000"}
    assert expected <= paths, paths
    if moved:
        # the arm along its trajectory, and the update's meshes
        assert summary["arm_samples"] > 0
        assert {"/world/robot/arm", "/world/robot/tcp"} <= paths
        assert "robot_time" in str(store.summary())
        assert sum(p.startswith("/world/meshes/") for p in paths) == summary["meshes"] >= 1
    assert not list(out.parent.glob(".recording-*")), "no temporary file left"


def test_record_without_the_rerun_sdk_says_how_to_get_it(fitted, tmp_path, monkeypatch):
    _, run, _ = fitted
    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(ingrid.IngridError, match="pip install"):
        ingrid.record(run, tmp_path / "run.rrd")
    assert not (tmp_path / "run.rrd").exists()


def test_stages_let_other_python_threads_run(tmp_path):
    """the stage runs without the interpreter's lock: this thread counts on meanwhile"""
    stamps, span = [], {}

    def render():
        span["start"] = time.perf_counter()
        ingrid.render(SCENES / "single_mug.json", tmp_path / "data", size=48, views=8,
                      eval_views=1, mask_noise=0.0)
        span["end"] = time.perf_counter()

    worker = threading.Thread(target=render)
    worker.start()
    while worker.is_alive():
        stamps.append(time.perf_counter())
    worker.join()
    start, end = span["start"], span["end"]
    middle = [t for t in stamps if start + 0.25 * (end - start) < t < end - 0.25 * (end - start)]
    assert len(middle) > 100, (len(middle), end - start)


def test_arm_points_follow_the_base():
    """the Panda's forward kinematics: 11 points from the base to the TCP, moved and turned
    with the base"""
    import numpy as np

    home = [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
    at = lambda base: np.frombuffer(ingrid._ingrid.arm_points([home], base),
                                    dtype="<f8").reshape(11, 3)
    origin = at([0.0, 0.0, 0.0])
    assert np.allclose(origin[0], 0.0)
    assert 0.3 < np.linalg.norm(origin[-1]) < 0.9, origin[-1]
    assert np.allclose(at([1.0, 2.0, 0.5]), origin + [1.0, 2.0, 0.5], atol=1e-9)
    turned = at([0.0, 0.0, 0.0, 90.0])
    assert np.allclose(turned[:, 0], -origin[:, 1], atol=1e-9)
    assert np.allclose(turned[:, 1], origin[:, 0], atol=1e-9)
    with pytest.raises(ingrid.IngridError, match=r"joints\[0\]"):
        ingrid._ingrid.arm_points([home[:6]], [0.0, 0.0, 0.0])
