"""A run as a rerun recording (`.rrd`, https://rerun.io): the training cameras with their
images, the surface points coloured by instance, each instance's box and mesh, the chosen
action of each component, and the arm along its trajectory on the `robot_time` timeline.

Needs the rerun SDK: `pip install ./python[rerun]` (or `pip install rerun-sdk`). Open the file
with `rerun RUN/recording.rrd`. World frame: metres, +Z up, the table at z = 0; cameras in
OpenGL axes (RUB), as the dataset's.
"""

from __future__ import annotations

import csv as _csv
import json as _json
import os as _os
import pathlib as _pathlib
import tempfile as _tempfile
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as _np

from . import _ingrid
from ._ingrid import IngridError

PathLike = Union[str, "_os.PathLike[str]"]

# one colour per instance (as the report's pictures), grey for a point in none
_PALETTE = _np.array([
    [230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
    [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212],
    [0, 128, 128], [220, 190, 255], [170, 110, 40], [128, 0, 0], [170, 255, 195],
], dtype=_np.uint8)
_GREY = _np.array([128, 128, 128], dtype=_np.uint8)

# instances.ply's vertex layout (identify/labelled_ply.rs)
_PLY_VERTEX = _np.dtype([
    ("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4"),
    ("red", "u1"), ("green", "u1"), ("blue", "u1"), ("instance", "<i4"), ("node", "<i4"),
    ("component", "<i4"), ("resolved", "u1"),
])


def _rerun() -> Any:
    try:
        import rerun
    except ImportError as e:
        raise IngridError("record needs the rerun SDK: pip install ./python[rerun] "
                          f"(or pip install rerun-sdk): {e}") from None
    return rerun


def _labelled_points(path: _pathlib.Path) -> _np.ndarray:
    """instances.ply's vertices (x, y, z, ..., instance, node, component, resolved)."""
    raw = path.read_bytes()
    end = raw.find(b"end_header\n")
    if not raw.startswith(b"ply\n") or end < 0:
        raise IngridError(f"{path}: not a PLY file")
    header = raw[:end].decode("ascii", "replace").split("\n")
    count = next((int(line.split()[2]) for line in header
                  if line.startswith("element vertex")), None)
    names = [line.split()[2] for line in header if line.startswith("property")]
    if count is None or names != list(_PLY_VERTEX.names):
        raise IngridError(f"{path}: not the labelled points ingrid writes (properties {names})")
    body = raw[end + len(b"end_header\n"):]
    if len(body) < count * _PLY_VERTEX.itemsize:
        raise IngridError(f"{path}: {count} vertices announced, {len(body)} bytes follow")
    return _np.frombuffer(body, dtype=_PLY_VERTEX, count=count)


def _labels(run: Any, run_dir: _pathlib.Path) -> Tuple[_np.ndarray, _np.ndarray, List[str]]:
    """Positions, each point's instance (-1: none) and each instance's name: the update's
    answer (instances.ply) when there is one, else the tree's connected components."""
    ply = run_dir / "instances.ply"
    if ply.is_file():
        v = _labelled_points(ply)
        positions = _np.stack([v["x"], v["y"], v["z"]], -1)
        labels = v["instance"].astype(_np.int64)
        names = []
        for k in range(int(labels.max(initial=-1)) + 1):
            mine = v[labels == k]
            node = int(mine["node"][0]) if len(mine) else -1
            how = "resolved" if len(mine) and mine["resolved"][0] else "passive guess"
            names.append(f"instance {k} (node {node}, {how})")
        return positions, labels, names
    positions, _ = run.points()
    tree = run.tree()
    labels = _np.full(len(positions), -1, dtype=_np.int64)
    for c, roots in enumerate(tree["components"]):
        for root in roots:
            labels[tree["nodes"][root]["points"]] = c
    names = [f"component {c} (roots {roots})" for c, roots in enumerate(tree["components"])]
    return positions, labels, names


def _log_cameras(rr: Any, rec: Any, data: _pathlib.Path) -> int:
    meta = _json.loads((data / "transforms.json").read_text())
    top = {k: meta.get(k) for k in ("fl_x", "fl_y", "cx", "cy", "w", "h")}
    logged = 0
    for i, f in enumerate(meta["frames"]):
        if f.get("split", "train") != "train":
            continue
        k = {key: f.get(key, top[key]) for key in top}
        m = _np.array(f["transform_matrix"], dtype=_np.float64)
        path = f"world/cameras/train_{i:03d}"
        rec.log(path, rr.Transform3D(translation=m[:3, 3], mat3x3=m[:3, :3]), static=True)
        rec.log(path, rr.Pinhole(focal_length=[k["fl_x"], k["fl_y"]],
                                 principal_point=[k["cx"], k["cy"]],
                                 resolution=[k["w"], k["h"]],
                                 camera_xyz=rr.ViewCoordinates.RUB,
                                 image_plane_distance=0.05), static=True)
        image = data / f["file_path"]
        if image.is_file():
            rec.log(path, rr.EncodedImage(path=image), static=True)
        logged += 1
    return logged


def _trajectory(path: _pathlib.Path) -> Tuple[_np.ndarray, _np.ndarray]:
    """trajectory.csv's times (s) and joint angles (rad, 7 per row)."""
    with path.open(newline="") as f:
        rows = list(_csv.DictReader(f))
    t = _np.array([float(r["t"]) for r in rows])
    q = _np.array([[float(r[f"q{j}"]) for j in range(1, 8)] for r in rows])
    return t, q


def _log_arm(rr: Any, rec: Any, run_dir: _pathlib.Path, execution: Dict[str, Any],
             max_samples: int) -> int:
    base = list(execution["robot_base"]) + [execution.get("robot_base_yaw_deg", 0.0)]
    rec.log("world/robot/base", rr.Points3D([base[:3]], radii=0.02, labels=["Panda base"]),
            static=True)
    files = sorted(run_dir.glob("trajectory*.csv"))
    samples = 0
    offset = 0.0
    for n, path in enumerate(files):
        t, q = _trajectory(path)
        if not len(t):
            continue
        keep = _np.unique(_np.linspace(0, len(t) - 1, min(len(t), max_samples)).astype(int))
        arm = _np.frombuffer(_ingrid.arm_points(q[keep].tolist(), base), dtype="<f8")
        arm = arm.reshape(len(keep), 11, 3)
        rec.log(f"world/robot/tcp_path_{n}", rr.LineStrips3D([arm[:, -1]], radii=0.002),
                static=True)
        for k, i in enumerate(keep):
            rec.set_time("robot_time", duration=offset + float(t[i]))
            rec.log("world/robot/arm", rr.LineStrips3D([arm[k]], radii=0.01))
            rec.log("world/robot/tcp", rr.Points3D([arm[k, -1]], radii=0.008))
        offset += float(t[-1])
        samples += len(keep)
    rec.reset_time()
    return samples


def record(run: PathLike, out: Optional[PathLike] = None, data: Optional[PathLike] = None,
           max_samples: int = 400) -> Dict[str, Any]:
    """Writes the run folder `run` as a rerun recording at `out` (default RUN/recording.rrd;
    written to a temporary file and renamed at the end). `data` is the dataset whose training
    cameras and images to show (default: the one the run was fitted on, when it is still
    there). `max_samples` bounds the arm's samples per trajectory. Returns what was recorded.
    """
    rr = _rerun()
    from . import Run

    run_dir = _pathlib.Path(run)
    r = Run(run_dir)
    out = run_dir / "recording.rrd" if out is None else _pathlib.Path(out)
    fit = r.fit()
    data = _pathlib.Path(fit["data"]) if data is None else _pathlib.Path(data)
    positions, labels, names = _labels(r, run_dir)
    colours = _np.where(labels[:, None] >= 0, _PALETTE[labels % len(_PALETTE)], _GREY)

    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _tempfile.mkstemp(prefix=".recording-", suffix=".rrd", dir=out.parent)
    _os.close(fd)
    try:
        rec = rr.RecordingStream("ingrid")
        rec.save(tmp)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        cameras = _log_cameras(rr, rec, data) if (data / "transforms.json").is_file() else 0
        rec.log("world/points", rr.Points3D(positions, colors=colours,
                                            class_ids=_np.maximum(labels, 0), radii=0.0015),
                static=True)
        mins, sizes, box_names = [], [], []
        for k, name in enumerate(names):
            mine = positions[labels == k]
            if len(mine):
                lo, hi = mine.min(0), mine.max(0)
                lo[2] = max(float(lo[2]), 0.0)
                mins.append(lo), sizes.append(hi - lo), box_names.append(name)
        if mins:
            rec.log("world/instances", rr.Boxes3D(mins=mins, sizes=sizes, labels=box_names,
                                                  colors=_PALETTE[_np.arange(len(mins))
                                                                  % len(_PALETTE)]),
                    static=True)
        actions = 0
        if (run_dir / "actions.json").is_file():
            plan = r.actions()
            tree = r.tree()
            origins, vectors, action_names = [], [], []
            for c in plan["components"]:
                if c.get("node") is None or c.get("displacement") is None:
                    continue
                points = positions[tree["nodes"][c["node"]]["points"]]
                origins.append(points.mean(0))
                vectors.append(c["displacement"])
                action_names.append(f"node {c['node']}: {c['direction_deg']:.0f} deg, "
                                    f"{c['distance_m']:.3f} m")
            if origins:
                rec.log("world/actions", rr.Arrows3D(origins=origins, vectors=vectors,
                                                     labels=action_names, radii=0.004),
                        static=True)
            actions = len(origins)
        samples = 0
        if (run_dir / "execution.json").is_file():
            samples = _log_arm(rr, rec, run_dir, r.execution(), max_samples)
        meshes = sorted((run_dir / "meshes").glob("instance_*.obj"))
        for mesh in meshes:
            rec.log(f"world/meshes/{mesh.stem}", rr.Asset3D(path=mesh), static=True)
        rec.flush()
        rec.disconnect()
        _os.replace(tmp, out)
    except BaseException:
        if _os.path.exists(tmp):
            _os.unlink(tmp)
        raise
    return {"out": str(out), "cameras": cameras, "points": int(len(positions)),
            "instances": len(names), "actions": actions, "arm_samples": samples,
            "meshes": len(meshes)}


def _main() -> None:
    import argparse

    p = argparse.ArgumentParser(prog="python -m ingrid.recording", description=record.__doc__)
    p.add_argument("run", help="the run folder")
    p.add_argument("--out", help="the .rrd file (default RUN/recording.rrd)")
    p.add_argument("--data", help="the dataset whose cameras to show (default: the run's)")
    p.add_argument("--max-samples", type=int, default=400,
                   help="the arm's samples per trajectory")
    a = p.parse_args()
    try:
        print(_json.dumps(record(a.run, a.out, a.data, a.max_samples)))
    except IngridError as e:
        raise SystemExit(f"error: {e}")


if __name__ == "__main__":
    _main()
