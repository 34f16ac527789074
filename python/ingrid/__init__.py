"""INGRID on wgpu from Python: the same stages as the `ingrid-gpu` command line, on the same
run folders (docs/python.md).

Every stage function writes the artifact the command of the same name writes and returns it
as Python objects (dicts and lists, the JSON file's keys); `Run` reads a run folder's
artifacts. Errors raise `IngridError` with the message the command line prints.
"""

from __future__ import annotations

import json as _json
import os as _os
from typing import Any, Dict, Optional, Sequence, Tuple, Union

import numpy as _np

from . import _ingrid
from ._ingrid import IngridError

PathLike = Union[str, "_os.PathLike[str]"]
Json = Dict[str, Any]

__all__ = [
    "IngridError",
    "Run",
    "check_data",
    "write_dataset",
    "render",
    "import_capture",
    "fit",
    "render_field",
    "points",
    "tree",
    "visibility",
    "plan",
    "execute",
    "update",
    "evaluate",
    "interact",
    "record",
]


def _path(p: PathLike) -> str:
    return _os.fspath(p)


def check_data(data: PathLike) -> Json:
    """The dataset folder's summary and warnings (`ingrid-gpu check-data`)."""
    return _json.loads(_ingrid.check_data(_path(data)))


def _array(name: str, value: Any, dtype: Any, shape: Tuple[Optional[int], ...]) -> _np.ndarray:
    """`value` as a C-ordered array of `dtype` whose shape matches `shape` (None: any)."""
    a = _np.ascontiguousarray(value, dtype=dtype)
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        want = "(" + ", ".join("?" if s is None else str(s) for s in shape) + ")"
        raise IngridError(f"{name}: shape {a.shape}, expected {want}")
    return a


def write_dataset(out: PathLike, images: Any, normals: Any, masks: Any,
                  world_from_camera: Any, intrinsics: Any, workspace_min: Sequence[float],
                  workspace_max: Sequence[float], splits: Optional[Sequence[str]] = None,
                  depth_m: Any = None, instances: Any = None,
                  source: Optional[Json] = None, overwrite: bool = False) -> "_os.PathLike[str]":
    """Writes views held as arrays as the dataset folder `out` (docs/dataset-format.md),
    checked as any dataset is, atomically. Returns the folder written.

    - `images`: uint8 (N, H, W, 3) RGB.
    - `normals`: float (N, H, W, 3) unit normals in the camera frame, OpenGL axes (+X right,
      +Y up, +Z towards the viewer); zero vectors are unknown.
    - `masks`: {"coarse": ..., "mid": ..., "fine": ...}, each integer (N, H, W) labels per
      view, 0 = unlabelled (the table).
    - `world_from_camera`: (N, 4, 4) camera-to-world, OpenGL camera axes, metres, world +Z
      up with the table at z = 0 (nerfstudio's transform_matrix).
    - `intrinsics`: (4,) or (N, 4) pinhole fx, fy, cx, cy in pixels (undistorted images).
    - `workspace_min`, `workspace_max`: the box the fields are fitted in, metres.
    - `splits`: "train" or "eval" per view (default: all "train").
    - `depth_m`, `instances`: optional ground truth for `evaluate`, (N, H, W) planar depth in
      metres (0: none) and object ids (0: none).
    """
    rgb = _array("images", images, _np.uint8, (None, None, None, 3))
    n, h, w, _ = rgb.shape
    nrm = _array("normals", normals, "<f4", (n, h, w, 3))
    if set(masks) != {"coarse", "mid", "fine"}:
        raise IngridError(f"masks: keys {sorted(masks)}, expected coarse, mid and fine")
    levels = [_array(f"masks[{k!r}]", masks[k], _np.int64, (n, h, w)) for k in ("coarse", "mid", "fine")]
    for k, m in zip(("coarse", "mid", "fine"), levels):
        if m.size and (m.min() < 0 or m.max() > 65535):
            raise IngridError(f"masks[{k!r}]: labels must lie in 0..65535")
    poses = _array("world_from_camera", world_from_camera, _np.float32, (n, 4, 4))
    k = _np.asarray(intrinsics, dtype=_np.float32)
    k = _array("intrinsics", _np.broadcast_to(k, (n, 4)) if k.shape == (4,) else k,
               _np.float32, (n, 4))
    splits = ["train"] * n if splits is None else list(splits)
    depth = None
    if depth_m is not None:
        d = _array("depth_m", depth_m, _np.float64, (n, h, w))
        if not _np.isfinite(d).all() or d.min() < 0:
            raise IngridError("depth_m: depths must be finite and not negative, metres")
        depth = _np.round(d * 1000.0).clip(0, 65535).astype("<u2").tobytes()
    ids = None
    if instances is not None:
        i = _array("instances", instances, _np.int64, (n, h, w))
        if i.size and (i.min() < 0 or i.max() > 65535):
            raise IngridError("instances: object ids must lie in 0..65535")
        ids = i.astype("<u2").tobytes()
    return _ingrid.write_dataset(
        _path(out), w, h, rgb.tobytes(), nrm.tobytes(),
        _np.stack(levels).astype("<u2").tobytes(), poses.tolist(), k.tolist(), splits,
        list(map(float, workspace_min)), list(map(float, workspace_max)), depth, ids,
        None if source is None else _json.dumps(source), overwrite)


def render(scene: PathLike, out: PathLike, size: int = 256, views: int = 50,
           eval_views: int = 33, mask_noise: float = 0.5, normal_noise_deg: float = 0.0,
           seed: int = 0, overwrite: bool = False) -> None:
    """Renders a scene file into a dataset folder (`ingrid-gpu render`)."""
    _ingrid.render(_path(scene), _path(out), size, views, eval_views, mask_noise,
                   normal_noise_deg, seed, overwrite)


def import_capture(capture: PathLike, sam: PathLike, normals: PathLike, out: PathLike,
                   scale: Optional[float] = None, metric: bool = False,
                   normal_frame: str = "opengl",
                   table_plane: Optional[Sequence[float]] = None,
                   plane_tolerance: float = 0.01,
                   workspace_size: Sequence[float] = (0.5, 0.6, 0.3),
                   table_area: float = 0.25, eval_every: int = 0,
                   overwrite: bool = False) -> Json:
    """A nerfstudio capture with SAM's automatic masks and normal images into a dataset
    (`ingrid-gpu import`, docs/real-data.md). `scale` is metres per capture unit; `metric=True`
    says the capture is in metres already. Returns the import's summary."""
    if scale is None and not metric:
        raise IngridError("the capture's scale is unknown: pass scale= (metres per capture "
                          "unit) or metric=True")
    if table_plane is not None and len(table_plane) != 4:
        raise IngridError("table_plane: takes four numbers A, B, C, D")
    return _json.loads(_ingrid.import_capture(
        _path(capture), _path(sam), _path(normals), _path(out),
        1.0 if scale is None else float(scale), normal_frame,
        None if table_plane is None else list(map(float, table_plane)), plane_tolerance,
        list(map(float, workspace_size)), table_area, eval_every, overwrite))


def fit(data: PathLike, run: PathLike, iters: Optional[int] = None,
        voxel: Optional[float] = None, rays: Optional[int] = None,
        feature_dim: Optional[int] = None, seed: int = 0, overrides: Sequence[str] = (),
        overwrite: bool = False) -> Json:
    """Fits the fields of the dataset `data` into the run folder `run` (`ingrid-gpu fit`);
    `overrides` are `--set KEY=VALUE` strings. Returns fit.json."""
    return _json.loads(_ingrid.fit(_path(data), _path(run), iters, voxel, rays, feature_dim,
                                   seed, list(overrides), overwrite))


def render_field(run: PathLike, data: PathLike, out: PathLike, frames: Sequence[int] = (),
                 overwrite: bool = False) -> Json:
    """Renders the run's field from the dataset's cameras into pictures in `out`
    (`ingrid-gpu render-field`; default frames: the first training and the first eval)."""
    return _json.loads(_ingrid.render_field(_path(run), _path(data), _path(out),
                                            list(frames), overwrite))


def points(run: PathLike, alpha: Optional[float] = None, overwrite: bool = False) -> Json:
    """The surface points of the run's field into points.safetensors and points.ply
    (`ingrid-gpu points`; `tree` makes them itself when they are missing). Returns
    {"points": count, "feature_dim": channels per level}."""
    if alpha is None:
        return _json.loads(_ingrid.points(_path(run), overwrite=overwrite))
    return _json.loads(_ingrid.points(_path(run), alpha, overwrite))


def tree(run: PathLike, overrides: Sequence[str] = (), overwrite: bool = False) -> Json:
    """Clusters the run's surface points into the instance tree (`ingrid-gpu tree`)."""
    return _json.loads(_ingrid.tree(_path(run), list(overrides), overwrite))


def visibility(run: PathLike, data: PathLike, overwrite: bool = False) -> Json:
    """The visibility field from the dataset's training rays (`ingrid-gpu visibility`);
    returns visibility.json."""
    return _json.loads(_ingrid.visibility(_path(run), _path(data), overwrite))


def plan(run: PathLike, data: PathLike, overrides: Sequence[str] = (),
         overwrite: bool = False) -> Json:
    """Scores every action and chooses one per component (`ingrid-gpu plan`); returns
    actions.json."""
    return _json.loads(_ingrid.plan(_path(run), _path(data), list(overrides), overwrite))


def execute(run: PathLike, scene: Optional[PathLike] = None, out: Optional[PathLike] = None,
            seed: int = 0, lift_m: float = 0.2, speed: float = 0.5,
            robot_base: Sequence[float] = (-0.5, 0.0, 0.0), overwrite: bool = False) -> Json:
    """Plans the pick and place of each component's action; with `scene`, moves the simulated
    world and renders the after-dataset into `out` (`ingrid-gpu execute`). `robot_base` is
    (x, y, z) or (x, y, z, yaw_deg) of the arm's base in the world frame (docs/robot.md).
    Returns execution.json."""
    return _json.loads(_ingrid.execute(_path(run), None if scene is None else _path(scene),
                                       None if out is None else _path(out), seed, lift_m,
                                       speed, list(map(float, robot_base)), overwrite))


def update(run: PathLike, data: PathLike, views: int = 2, first_view: int = 0,
           method: str = "update+finetune+visibility", overrides: Sequence[str] = ()) -> Json:
    """Identifies the instances in `views` new views of the changed scene (`data`) and
    updates the geometry (`ingrid-gpu update`). Returns {"update": update.json,
    "instances": instances.json or None}."""
    return _json.loads(_ingrid.update(_path(run), _path(data), views, first_view, method,
                                      list(overrides)))


def evaluate(run: PathLike, data: PathLike, before: Optional[PathLike] = None,
             views: Sequence[int] = (2, 4, 8, 16), trials: int = 3,
             methods: Sequence[str] = (), overrides: Sequence[str] = ()) -> Json:
    """Tables I and II for the run and its after-dataset `data` (`ingrid-gpu eval`); writes
    eval.json and report.md, returns eval.json."""
    return _json.loads(_ingrid.evaluate(_path(run), _path(data),
                                        None if before is None else _path(before),
                                        list(views), trials, list(methods), list(overrides)))


def interact(run: PathLike, before: PathLike, scene: PathLike, after: PathLike,
             views: int = 2, eval_views: Sequence[int] = (2, 4, 8, 16), trials: int = 3,
             methods: Sequence[str] = (), seed: int = 0, lift_m: float = 0.2,
             speed: float = 0.5, robot_base: Sequence[float] = (-0.5, 0.0, 0.0),
             overrides: Sequence[str] = ()) -> Json:
    """One interaction on the fitted run, every stage's files rewritten (what `ingrid-gpu
    demo` does after its fit): visibility from `before`, tree, plan, execute in the simulated
    world `scene` (the after-dataset rendered into `after`), update from `views` new views,
    eval. Returns {"eval", "execution", "report" (report.md's path), "unresolved" (the roots
    of the components left to a later interaction)}. `overrides` are `update`'s
    `--set KEY=VALUE` strings, for the update and the evaluation's."""
    return _json.loads(_ingrid.interact(_path(run), _path(before), _path(scene), _path(after),
                                        views, list(eval_views), trials, list(methods), seed,
                                        lift_m, speed, list(map(float, robot_base)),
                                        list(overrides)))


class Run:
    """A run folder: each method reads one artifact (docs/run-folder.md) as Python objects."""

    def __init__(self, path: PathLike) -> None:
        self._files = _ingrid.RunFiles(_path(path))

    @property
    def path(self) -> "_os.PathLike[str]":
        return self._files.dir()

    def check(self, *made: str) -> None:
        """Raises `IngridError` when what the artifacts `made` were made from changed."""
        self._files.check(list(made))

    def fit(self) -> Json:
        return _json.loads(self._files.fit())

    def tree(self) -> Json:
        return _json.loads(self._files.tree())

    def visibility(self) -> Json:
        return _json.loads(self._files.visibility())

    def actions(self) -> Json:
        return _json.loads(self._files.actions())

    def execution(self) -> Json:
        return _json.loads(self._files.execution())

    def instances(self) -> Json:
        return _json.loads(self._files.instances())

    def update(self) -> Json:
        return _json.loads(self._files.update())

    def eval(self) -> Json:
        return _json.loads(self._files.eval())

    def provenance(self) -> Json:
        return _json.loads(self._files.provenance())

    def points(self) -> Tuple[_np.ndarray, _np.ndarray]:
        """The surface points: (positions, normals), float32 arrays of shape (N, 3), metres in
        the world frame (+Z up, the table at z = 0)."""
        positions, normals = self._files.points()
        return (_np.frombuffer(positions, dtype="<f4").reshape(-1, 3).copy(),
                _np.frombuffer(normals, dtype="<f4").reshape(-1, 3).copy())

    def __repr__(self) -> str:
        return f"Run({self.path!r})"


from .recording import record  # noqa: E402  (recording.py uses Run, defined above)
