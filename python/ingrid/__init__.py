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
    "render",
    "fit",
    "tree",
    "visibility",
    "plan",
    "execute",
    "update",
    "evaluate",
]


def _path(p: PathLike) -> str:
    return _os.fspath(p)


def check_data(data: PathLike) -> Json:
    """The dataset folder's summary and warnings (`ingrid-gpu check-data`)."""
    return _json.loads(_ingrid.check_data(_path(data)))


def render(scene: PathLike, out: PathLike, size: int = 256, views: int = 50,
           eval_views: int = 33, mask_noise: float = 0.5, normal_noise_deg: float = 0.0,
           seed: int = 0, overwrite: bool = False) -> None:
    """Renders a scene file into a dataset folder (`ingrid-gpu render`)."""
    _ingrid.render(_path(scene), _path(out), size, views, eval_views, mask_noise,
                   normal_noise_deg, seed, overwrite)


def fit(data: PathLike, run: PathLike, iters: Optional[int] = None,
        voxel: Optional[float] = None, rays: Optional[int] = None,
        feature_dim: Optional[int] = None, seed: int = 0, overrides: Sequence[str] = (),
        overwrite: bool = False) -> Json:
    """Fits the fields of the dataset `data` into the run folder `run` (`ingrid-gpu fit`);
    `overrides` are `--set KEY=VALUE` strings. Returns fit.json."""
    return _json.loads(_ingrid.fit(_path(data), _path(run), iters, voxel, rays, feature_dim,
                                   seed, list(overrides), overwrite))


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
            seed: int = 0, overwrite: bool = False) -> Json:
    """Plans the pick and place of each component's action; with `scene`, moves the simulated
    world and renders the after-dataset into `out` (`ingrid-gpu execute`). Returns
    execution.json."""
    return _json.loads(_ingrid.execute(_path(run), None if scene is None else _path(scene),
                                       None if out is None else _path(out), seed, overwrite))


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
        return (_np.asarray(positions, dtype=_np.float32).reshape(-1, 3),
                _np.asarray(normals, dtype=_np.float32).reshape(-1, 3))

    def __repr__(self) -> str:
        return f"Run({self.path!r})"
