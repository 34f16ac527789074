#!/usr/bin/env python3
"""Reliability sweep (issue 16): bad inputs and faults against every command of `ingrid-gpu`.

    python3 tools/reliability_sweep.py [--bin target/release/ingrid-gpu] [--work DIR]
                                       [--out docs/reliability.md] [--only SUBSTRING]

Builds a tiny dataset and run once (touching_blocks at 48 x 48, 8 + 3 views, a 1 cm grid, 300 steps),
then runs each case on its own copy: a flag out of range, a missing or foreign path, a corrupted
transforms.json, scene file, safetensors header, tree.json or actions.json, a re-run or a killed
fit. Each case says whether the command must refuse (`bad`) or accept (`ok`) and which files
must come out of a refusal unchanged. A verdict per case:
  clean error        refused with a message, exit 1 or 2, nothing watched changed
  accepted           a valid input accepted (exit 0)
  warned             accepted with a warning, where the case asks for one (check-data)
  PANIC              exit 101, a signal, or "panicked at" in stderr
  HANG               still running after the case's timeout
  SILENT ACCEPTANCE  a bad input accepted (exit 0)
  WRONG REFUSAL      a valid input refused
  DAMAGED OUTPUT     a watched file changed or vanished, or a refused command left its output
Writes the table as Markdown to --out; exits 1 when any case is a PANIC, HANG, SILENT
ACCEPTANCE or DAMAGED OUTPUT. Python's standard library only.
"""

import argparse
import hashlib
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BAD_VERDICTS = ("PANIC", "HANG", "SILENT ACCEPTANCE", "DAMAGED OUTPUT")


def run(binary, args, cwd, timeout):
    env = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp"))
    start = time.time()
    p = subprocess.Popen(
        [str(binary), "--quiet", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        start_new_session=True,
    )
    try:
        out, err = p.communicate(timeout=timeout)
        return p.returncode, out.decode(errors="replace"), err.decode(errors="replace"), time.time() - start
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        return None, out.decode(errors="replace"), err.decode(errors="replace"), time.time() - start


def digest(path):
    """A hash of a file or of a folder's files (names and contents); None when absent."""
    path = Path(path)
    if not path.exists():
        return None
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        h.update(str(f.relative_to(path.parent)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


# ---- the fixtures ----

def build_fixtures(binary, base):
    """base/data, base/run (fitted, with points, tree, visibility, actions, execution),
    base/after (the after-dataset) and base/other (a dataset of another scene)."""
    if (base / "ready").exists():
        return
    shutil.rmtree(base, ignore_errors=True)
    base.mkdir(parents=True)
    steps = [
        ["render", "--scene", "assets/scenes/touching_blocks.json", "--out", f"{base}/data",
         "--size", "48", "--views", "8", "--eval-views", "3"],
        ["render", "--scene", "assets/scenes/single_mug.json", "--out", f"{base}/other",
         "--size", "48", "--views", "8", "--eval-views", "3"],
        ["fit", "--data", f"{base}/data", "--out", f"{base}/run", "--iters", "300", "--rays", "2048", "--voxel", "0.01",
         "--feature-dim", "2"],
        ["visibility", "--run", f"{base}/run", "--data", f"{base}/data", "--frames", "0"],
        ["tree", "--run", f"{base}/run", "--data", f"{base}/data"],
        ["plan", "--run", f"{base}/run", "--data", f"{base}/data", "--set", "views=4",
         "--set", "view_size=32"],
        ["execute", "--run", f"{base}/run", "--scene", "assets/scenes/touching_blocks.json",
         "--out", f"{base}/after"],
    ]
    for args in steps:
        rc, out, err, _ = run(binary, args, ROOT, 900)
        if rc != 0:
            sys.exit(f"fixture step {' '.join(args)} failed ({rc}):\n{err[-2000:]}")
    (base / "ready").write_text("")


# ---- helpers that corrupt a case's copy ----

def edit_json(path, change):
    path = Path(path)
    doc = json.loads(path.read_text())
    changed = change(doc)
    path.write_text(json.dumps(changed if isinstance(changed, dict) else doc))


def write(path, data):
    path = Path(path)
    path.write_bytes(data if isinstance(data, bytes) else data.encode())


def frame0(change):
    def f(d):
        change(d["frames"][0])
    return lambda c: edit_json(c / "data/transforms.json", f)


def transforms(change):
    return lambda c: edit_json(c / "data/transforms.json", change)


def safetensors_header(path, change):
    """Rewrites the JSON header of a safetensors file (keeping its data)."""
    def f(c):
        p = c / path
        b = p.read_bytes()
        n = struct.unpack("<Q", b[:8])[0]
        header = json.loads(b[8:8 + n])
        changed = change(header)
        h = json.dumps(changed if isinstance(changed, dict) else header).encode()
        h += b" " * (-len(h) % 8)
        p.write_bytes(struct.pack("<Q", len(h)) + h + b[8 + n:])
    return f


def first_tensor(header):
    return next(k for k in header if k != "__metadata__")


def tree_edit(change):
    return lambda c: edit_json(c / "run/tree.json", change)


def actions_edit(change):
    return lambda c: edit_json(c / "run/actions.json", change)


def scene_file(text):
    return lambda c: write(c / "scene.json", text)


MUG = '{"id": 1, "name": "mug", "mesh": {"mug": {"radius": 0.04, "height": 0.095, "wall": 0.004}}, "position": [0, 0, 0], "rpy_deg": [0, 0, 0], "color": [0.8, 0.2, 0.2]}'


def scene(objects):
    return scene_file('{"name": "s", "objects": [' + objects + "]}")


def set_key(path, value):
    """`path` like "a.b.0.c" into a JSON document."""
    keys = path.split(".")

    def f(d):
        x = d
        for k in keys[:-1]:
            x = x[int(k)] if isinstance(x, list) else x[k]
        last = keys[-1]
        if value is DELETE:
            if isinstance(x, list):
                del x[int(last)]
            else:
                del x[last]
        elif isinstance(x, list):
            x[int(last)] = value
        else:
            x[last] = value
    return f


DELETE = object()
# datasets that check-data must warn about (issue 16, point 6) rather than refuse
WARN_ONLY = ("two frames with one image", "every mask empty (no labelled pixel)", "no training frame",
             "workspace 2 km wide", "two frames with one image (fit)")


def kill_fit_midway(binary, c):
    """Starts a fit into a fresh run and kills it after two seconds."""
    env = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp"))
    p = subprocess.Popen(
        [str(binary), "--quiet", "fit", "--data", str(c / "data"), "--out", str(c / "killed"),
         "--iters", "100000", "--voxel", "0.01"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
        start_new_session=True)
    time.sleep(2.0)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()


# ---- the cases: (group, what, args, expect, prepare, watch, timeout) ----

def cases():
    D, R, A, O = "{c}/data", "{c}/run", "{c}/after", "{c}/other"
    fit = ["fit", "--data", D, "--out", "{c}/new", "--iters", "5", "--voxel", "0.01", "--feature-dim", "2"]
    out = []

    def case(group, what, args, expect="bad", prepare=None, watch=(), timeout=120):
        out.append(dict(group=group, what=what, args=args, expect=expect, prepare=prepare,
                        watch=list(watch), timeout=timeout))

    # flags out of range
    for flag, value in [("--size", "0"), ("--views", "0"), ("--repeats", "0"), ("--size", "100000")]:
        case("flags", f"bench {flag} {value}", ["bench", flag, value, "--repeats", "1"] if flag != "--repeats" else ["bench", flag, value])
    case("flags", "bench --warm-up 0 with a dataset", ["bench", "--fit-data", D, "--warm-up", "0", "--repeats", "1", "--size", "16", "--views", "1", "--set", "voxel=0.01", "--set", "features.dim=2"], expect="ok", timeout=300)
    for flag, value in [("--iters", "0"), ("--voxel", "0"), ("--voxel", "-0.01"), ("--voxel", "nan"),
                        ("--voxel", "inf"), ("--voxel", "1e-9"), ("--voxel", "1e-4"), ("--rays", "0"),
                        ("--feature-dim", "1000"), ("--seed", "-1")]:
        case("flags", f"fit {flag} {value}", with_flag(fit, flag, value))
    for key, value in [("no_such_key", "1"), ("w_tv", "abc"), ("lr_density", "nan"), ("lr_density", "1e30"),
                       ("features.dim", "-1"), ("rays_per_step", "1.5"), ("features", "3"), ("samples_per_voxel", "0"),
                       ("carve_fraction", "2")]:
        case("flags", f"fit --set {key}={value}", fit + ["--set", f"{key}={value}"])
    render = ["render", "--scene", "assets/scenes/single_mug.json", "--out", "{c}/r", "--size", "32", "--views", "2", "--eval-views", "1"]
    case("flags", "render --eval-views 0 (a dataset without eval frames)", with_flag(render, "--eval-views", "0"), expect="ok")
    for flag, value in [("--size", "0"), ("--views", "0"), ("--mask-noise", "-1"),
                        ("--mask-noise", "nan"), ("--mask-noise", "5"), ("--normal-noise-deg", "-5"),
                        ("--fov-deg", "0"), ("--fov-deg", "180"), ("--radius", "0"), ("--radius", "-1"),
                        ("--size", "100000")]:
        render = ["render", "--scene", "assets/scenes/single_mug.json", "--out", "{c}/r", "--size", "32", "--views", "2", "--eval-views", "1"]
        case("flags", f"render {flag} {value}", with_flag(render, flag, value))
    for flag, value in [("--views", "0"), ("--views", "1000"), ("--first-view", "1000"), ("--method", "magic"),
                        ("--set", "finetune.iters=-3"), ("--set", "identify.threshold_px=nan")]:
        case("flags", f"update {flag} {value}", ["update", "--run", R, "--data", A, flag, value], watch=["run"])
    for flag, value in [("--views", "0"), ("--views", "2,x"), ("--views", "2,16"), ("--trials", "0"), ("--methods", "magic")]:
        case("flags", f"eval {flag} {value}", ["eval", "--run", R, "--data", A, flag, value], watch=["run"])
    for flag, value in [("--alpha", "0"), ("--alpha", "2"), ("--alpha", "nan")]:
        case("flags", f"points {flag} {value}", ["points", "--run", R, flag, value, "--overwrite"], watch=["run/points.safetensors"])
    for flag, value in [("--min-cluster-size", "0"), ("--min-samples", "0"), ("--selection-epsilon", "-1"), ("--set", "nonsense=1")]:
        case("flags", f"tree {flag} {value}", ["tree", "--run", R, f"{flag}={value}", "--overwrite"], watch=["run/tree.json"])
    for value in ["views=0", "view_size=0", "max_distance_m=-1", "directions=0", "no_such_key=1"]:
        case("flags", f"plan --set {value}", ["plan", "--run", R, "--data", D, "--set", value, "--overwrite"], watch=["run/actions.json"])
    for flag, value in [("--speed", "0"), ("--speed", "5"), ("--lift-m", "-1"), ("--lift-m", "nan")]:
        case("flags", f"execute {flag} {value}", ["execute", "--run", R, f"{flag}={value}", "--overwrite"], watch=["run/execution.json"])
    case("flags", "render-field --frames 999", ["render-field", "--run", R, "--data", D, "--out", "{c}/rf", "--frames", "999"])
    case("flags", "visibility --frames 999", ["visibility", "--run", R, "--data", D, "--frames", "999", "--overwrite"], watch=["run/visibility.safetensors"])
    case("flags", "preview --frame 999", ["preview", D, "--frame", "999", "--out", "{c}/p.png"])
    case("flags", "demo --steps 0", ["demo", "--steps", "0", "--out", "{c}/demo"])
    case("flags", "demo --fit-iters 0", ["demo", "--fit-iters", "0", "--out", "{c}/demo"])
    case("flags", "demo --scene no_such_scene", ["demo", "--scene", "no_such_scene", "--out", "{c}/demo"])

    # paths
    case("paths", "fit --data that does not exist", ["fit", "--data", "{c}/nowhere", "--out", "{c}/new"])
    case("paths", "fit --data a file", ["fit", "--data", D + "/transforms.json", "--out", "{c}/new"])
    case("paths", "fit --data /dev/null", ["fit", "--data", "/dev/null", "--out", "{c}/new"])
    case("paths", "fit --out inside the dataset", ["fit", "--data", D, "--out", D, "--iters", "5"], watch=["data"])
    case("paths", "fit --out an existing run without --overwrite", fit[:4] + [R] + fit[5:], watch=["run"])
    case("paths", "fit --out a folder of unrelated files", fit[:4] + ["{c}/mine"] + fit[5:],
         prepare=lambda c: (c / "mine").mkdir() or write(c / "mine/thesis.tex", "x"), watch=["mine"])
    case("paths", "render --out a folder of unrelated files --overwrite", ["render", "--scene", "assets/scenes/single_mug.json", "--out", "{c}/mine", "--size", "32", "--views", "2", "--eval-views", "1", "--overwrite"],
         prepare=lambda c: (c / "mine").mkdir() or write(c / "mine/thesis.tex", "x"), watch=["mine"])
    case("paths", "render --out a file", ["render", "--scene", "assets/scenes/single_mug.json", "--out", "{c}/afile", "--size", "32", "--views", "2", "--eval-views", "1"],
         prepare=lambda c: write(c / "afile", "x"), watch=["afile"])
    case("paths", "render --scene a folder", ["render", "--scene", "assets/scenes", "--out", "{c}/r"])
    case("paths", "render --scene /dev/zero", ["render", "--scene", "/dev/zero", "--out", "{c}/r"], timeout=30)
    case("paths", "render --scene missing", ["render", "--scene", "{c}/none.json", "--out", "{c}/r"])
    case("paths", "render-field --out the run", ["render-field", "--run", R, "--data", D, "--out", R], watch=["run"])
    case("paths", "render-field --out the dataset", ["render-field", "--run", R, "--data", D, "--out", D], watch=["data"])
    case("paths", "visibility --run that does not exist", ["visibility", "--run", "{c}/nowhere", "--data", D])
    case("paths", "visibility --run a dataset", ["visibility", "--run", D, "--data", D], watch=["data"])
    case("paths", "tree --run an empty folder", ["tree", "--run", "{c}/empty"], prepare=lambda c: (c / "empty").mkdir())
    case("paths", "update --data the before-dataset", ["update", "--run", R, "--data", D], expect="ok")
    case("paths", "update --data a dataset of another scene", ["update", "--run", R, "--data", O], watch=["run/tree.json", "run/field.safetensors"])
    case("paths", "eval --before a dataset of another scene", ["eval", "--run", R, "--data", A, "--before", O, "--views", "2", "--trials", "1", "--methods", "update"], watch=["run/tree.json"])
    case("paths", "execute --out the run", ["execute", "--run", R, "--scene", "assets/scenes/touching_blocks.json", "--out", R, "--overwrite"], watch=["run"])
    case("paths", "check-data a run folder", ["check-data", R])
    case("paths", "preview --out into a missing folder", ["preview", D, "--out", "{c}/no/such/dir/p.png"])
    if os.geteuid() != 0:  # root writes into a read-only folder anyway
        case("paths", "fit --out in a read-only folder", fit[:4] + ["{c}/ro/new"] + fit[5:],
             prepare=lambda c: (c / "ro").mkdir() or os.chmod(c / "ro", 0o555))

    # transforms.json
    tj = lambda: ["check-data", D]
    for what, prep in [
        ("empty file", lambda c: write(c / "data/transforms.json", "")),
        ("not JSON", lambda c: write(c / "data/transforms.json", "{frames: [")),
        ("a JSON array", lambda c: write(c / "data/transforms.json", "[]")),
        ("no frames", transforms(set_key("frames", DELETE))),
        ("frames empty", transforms(set_key("frames", []))),
        ("frames a string", transforms(set_key("frames", "x"))),
        ("fl_x 0", transforms(set_key("fl_x", 0))),
        ("fl_x negative", transforms(set_key("fl_x", -100))),
        ("fl_x a string", transforms(set_key("fl_x", "274"))),
        ("w 0", transforms(set_key("w", 0))),
        ("w not the images' width", transforms(set_key("w", 64))),
        ("w 1e9", transforms(set_key("w", 1000000000))),
        ("camera_model OPENCV with k1", transforms(lambda d: d.update(camera_model="OPENCV", k1=0.2))),
        ("camera_model OPENCV_FISHEYE", transforms(set_key("camera_model", "OPENCV_FISHEYE"))),
        ("workspace_min above workspace_max", transforms(set_key("ingrid.workspace_min", [0.3, 0.3, 0.3]))),
        ("workspace NaN (as a string)", transforms(set_key("ingrid.workspace_max", ["nan", 0.3, 0.3]))),
        ("workspace of 2 numbers", transforms(set_key("ingrid.workspace_max", [0.3, 0.3]))),
        ("workspace 2 km wide", transforms(lambda d: d["ingrid"].update(workspace_min=[-1000, -1000, 0], workspace_max=[1000, 1000, 1]))),
        ("frame without file_path", frame0(lambda f: f.pop("file_path"))),
        ("file_path to a missing image", frame0(lambda f: f.update(file_path="images/none.png"))),
        ("file_path escaping the folder", frame0(lambda f: f.update(file_path="../../../../etc/passwd"))),
        ("transform_matrix 3 x 4", frame0(lambda f: f.update(transform_matrix=f["transform_matrix"][:3]))),
        ("transform_matrix all zeros", frame0(lambda f: f.update(transform_matrix=[[0] * 4] * 4))),
        ("transform_matrix with a string", frame0(lambda f: f["transform_matrix"][0].__setitem__(0, "x"))),
        ("transform_matrix scaled x2 (not a rotation)", frame0(lambda f: f.update(transform_matrix=[[2 * x for x in r[:3]] + [r[3]] for r in f["transform_matrix"][:3]] + [[0, 0, 0, 1]]))),
        ("a mask path to a missing file", frame0(lambda f: f["mask_paths"].update(mid="masks/mid/none.png"))),
        ("a mask level missing", frame0(lambda f: f["mask_paths"].pop("fine"))),
        ("a normal path to a missing file", frame0(lambda f: f.update(normal_path="normals/none.png"))),
        ("split neither train nor eval", frame0(lambda f: f.update(split="test"))),
        ("two frames with one image", transforms(lambda d: d["frames"][1].update(file_path=d["frames"][0]["file_path"]))),
        ("no training frame", transforms(lambda d: [f.update(split="eval") for f in d["frames"]])),
        ("an image that is not a PNG", lambda c: write(c / "data/images/train_000.png", "not a png")),
        ("a mask of another size and format", lambda c: shutil.copy(ROOT / "docs/images/ycb_clutter_masks.png", c / "data/masks/mid/train_000.png")),
        ("a mask that is a folder", lambda c: (c / "data/masks/mid/train_000.png").unlink() or (c / "data/masks/mid/train_000.png").mkdir()),
        ("every mask empty (no labelled pixel)", lambda c: blank_masks(c / "data")),
    ]:
        warn = what in WARN_ONLY
        case("transforms.json", what, tj(), prepare=prep, expect="warn" if warn else "bad")
        fit_warns = what + " (fit)" in WARN_ONLY
        case("transforms.json", what + " (fit)", fit, prepare=prep, watch=["data"],
             expect="warn" if fit_warns else "bad")

    # scene files
    for what, prep in [
        ("not JSON", scene_file("{")),
        ("no objects", scene_file('{"name": "s", "objects": []}')),
        ("unknown mesh kind", scene('{"id": 1, "name": "x", "mesh": {"teapot": {}}, "position": [0,0,0], "rpy_deg": [0,0,0], "color": [1,1,1]}')),
        ("negative radius", scene(MUG.replace('"radius": 0.04', '"radius": -0.04'))),
        ("wall thicker than the radius", scene(MUG.replace('"wall": 0.004', '"wall": 0.5'))),
        ("position of 2 numbers", scene(MUG.replace('"position": [0, 0, 0]', '"position": [0, 0]'))),
        ("position a string", scene(MUG.replace('"position": [0, 0, 0]', '"position": "origin"'))),
        ("object 5 m away", scene(MUG.replace('"position": [0, 0, 0]', '"position": [5, 0, 0]'))),
        ("object below the table", scene(MUG.replace('"position": [0, 0, 0]', '"position": [0, 0, -0.5]'))),
        ("two objects with one id", scene(MUG + "," + MUG.replace('"position": [0, 0, 0]', '"position": [0.1, 0, 0]'))),
        ("object id 0", scene(MUG.replace('"id": 1', '"id": 0'))),
        ("mesh file missing", scene('{"id": 1, "name": "x", "mesh": {"file": {"path": "none.stl"}}, "position": [0,0,0], "rpy_deg": [0,0,0], "color": [1,1,1]}')),
        ("mesh file garbage", lambda c: write(c / "g.stl", "garbage") or scene('{"id": 1, "name": "x", "mesh": {"file": {"path": "g.stl"}}, "position": [0,0,0], "rpy_deg": [0,0,0], "color": [1,1,1]}')(c)),
        ("mesh file with no triangles", lambda c: write(c / "e.obj", "v 0 0 0\n") or scene('{"id": 1, "name": "x", "mesh": {"file": {"path": "e.obj"}}, "position": [0,0,0], "rpy_deg": [0,0,0], "color": [1,1,1]}')(c)),
        ("mesh scale 0", lambda c: write(c / "t.obj", "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n") or scene('{"id": 1, "name": "x", "mesh": {"file": {"path": "t.obj", "scale": 0}}, "position": [0,0,0], "rpy_deg": [0,0,0], "color": [1,1,1]}')(c)),
        ("unknown key", scene(MUG.replace('"color"', '"colour"'))),
    ]:
        case("scene file", what, ["render", "--scene", "{c}/scene.json", "--out", "{c}/r", "--size", "32", "--views", "2", "--eval-views", "1"], prepare=prep)

    # safetensors
    for name, path, cmd in [("field", "run/field.safetensors", ["points", "--run", R, "--overwrite"]),
                            ("points", "run/points.safetensors", ["tree", "--run", R, "--overwrite"]),
                            ("visibility", "run/visibility.safetensors", ["plan", "--run", R, "--data", D, "--overwrite"])]:
        for what, prep in [
            ("truncated", lambda c, p=path: write(c / p, (c / p).read_bytes()[:100])),
            ("empty", lambda c, p=path: write(c / p, b"")),
            ("header length 2^60", lambda c, p=path: write(c / p, struct.pack("<Q", 1 << 60) + (c / p).read_bytes()[8:])),
            ("header not JSON", lambda c, p=path: write(c / p, struct.pack("<Q", 8) + b"{{{{{{{{" + (c / p).read_bytes()[16:])),
            ("a tensor's shape larger than its data", safetensors_header(path, lambda h: h[first_tensor(h)].update(shape=[10 ** 6] + h[first_tensor(h)]["shape"][1:]))),
            ("a tensor's offsets past the end", safetensors_header(path, lambda h: h[first_tensor(h)].update(data_offsets=[0, 10 ** 9]))),
            ("a tensor of dtype F64", safetensors_header(path, lambda h: h[first_tensor(h)].update(dtype="F64"))),
            ("a tensor missing", safetensors_header(path, lambda h: (h.pop(first_tensor(h)), h)[1])),
            ("voxel_size 0", safetensors_header(path, lambda h: h.setdefault("__metadata__", {}).update(voxel_size="0"))),
            ("voxel_size NaN", safetensors_header(path, lambda h: h.setdefault("__metadata__", {}).update(voxel_size="NaN"))),
            ("metadata dims of another grid", safetensors_header(path, lambda h: h.setdefault("__metadata__", {}).update(dims="[7,7,7]"))),
        ]:
            if name == "points" and "dims" in what:
                continue  # a points file has no grid
            case("safetensors", f"{name}: {what}", cmd, prepare=prep)
    case("safetensors", "field: NaN values", ["points", "--run", R, "--overwrite"], prepare=nan_field)

    # tree.json
    for what, change in [
        ("not JSON", None),
        ("a cycle", lambda t: [t["nodes"][0].update(parent=len(t["nodes"]) - 1), t["nodes"][-1]["children"].append(0)]),
        ("a node its own child", lambda t: t["nodes"][0]["children"].append(0)),
        ("a dangling child", lambda t: t["nodes"][0]["children"].append(999)),
        ("a root that does not exist", set_key("roots", [999])),
        ("no roots", set_key("roots", [])),
        ("a point index past the points", lambda t: t["nodes"][0]["points"].append(10 ** 7)),
        ("a node with no points", lambda t: t["nodes"][0].update(points=[])),
        ("a component naming a missing node", set_key("components", [[999]])),
        ("nodes a string", set_key("nodes", "x")),
        ("level unknown", lambda t: t["nodes"][0].update(level="ultra")),
    ]:
        prep = (lambda c: write(c / "run/tree.json", "{")) if change is None else tree_edit(change)
        case("tree.json", what + " (plan)", ["plan", "--run", R, "--data", D, "--overwrite"], prepare=prep, timeout=60)
        case("tree.json", what + " (execute)", ["execute", "--run", R, "--overwrite"], prepare=prep, timeout=60, watch=["run/execution.json"])

    # actions.json
    comps = lambda f: actions_edit(lambda a: [f(x) for x in a["components"]])
    for what, prep in [
        ("not JSON", lambda c: write(c / "run/actions.json", "{")),
        ("a component whose node does not exist", comps(lambda x: x.update(node=999))),
        ("a component whose roots do not exist", comps(lambda x: x.update(roots=[999]))),
        ("no components", actions_edit(set_key("components", []))),
        ("a distance of null", comps(lambda x: x.update(distance_m=None))),
        ("a displacement of 2 numbers", comps(lambda x: x.update(displacement=x["displacement"][:2]))),
        ("a displacement of 100 m", comps(lambda x: x.update(displacement=[100.0, 0.0, 0.0]))),
        ("a direction that is a string", comps(lambda x: x.update(direction_deg="north"))),
        ("components a number", actions_edit(set_key("components", 3))),
        ("workspace_max missing", actions_edit(set_key("workspace_max", DELETE))),
    ]:
        case("actions.json", what, ["execute", "--run", R, "--overwrite"], prepare=prep, timeout=60, watch=["run/execution.json"])
    case("actions.json", "every component infeasible", ["execute", "--run", R, "--overwrite"],
         prepare=comps(lambda x: x.update(feasible=False)), timeout=60, watch=["run/execution.json"])

    # re-runs and faults
    case("re-runs", "fit killed midway, then visibility on its run", ["visibility", "--run", "{c}/killed", "--data", D],
         prepare="kill")
    case("re-runs", "fit killed midway, then fit into it again", fit[:4] + ["{c}/killed"] + fit[5:], prepare="kill", expect="ok")
    case("re-runs", "tree again without --overwrite", ["tree", "--run", R], watch=["run/tree.json"])
    case("re-runs", "points again without --overwrite", ["points", "--run", R], watch=["run/points.safetensors"])
    case("re-runs", "visibility again without --overwrite", ["visibility", "--run", R, "--data", D], watch=["run/visibility.safetensors"])
    case("re-runs", "plan again without --overwrite", ["plan", "--run", R, "--data", D], watch=["run/actions.json"])
    case("re-runs", "visibility with another dataset than the fit's", ["visibility", "--run", R, "--data", O, "--overwrite"], watch=["run/visibility.safetensors"])
    case("re-runs", "tree scored against another dataset than the fit's", ["tree", "--run", R, "--data", O, "--overwrite"], watch=["run/tree_eval.json"])
    case("re-runs", "plan with another dataset than the fit's", ["plan", "--run", R, "--data", O, "--overwrite"], watch=["run/actions.json"])
    case("re-runs", "update without execution.json", ["update", "--run", R, "--data", A], expect="ok",
         prepare=lambda c: (c / "run/execution.json").unlink())
    case("re-runs", "eval without execution.json", ["eval", "--run", R, "--data", A, "--views", "2", "--trials", "1", "--methods", "update"],
         prepare=lambda c: (c / "run/execution.json").unlink(), expect="ok")
    case("re-runs", "fit --overwrite, then execute with the old actions", ["execute", "--run", R, "--overwrite"],
         prepare=refit, watch=["run/field.safetensors"])
    case("re-runs", "field.safetensors replaced by hand, then tree (points made from the old field)",
         ["tree", "--run", R, "--overwrite"], prepare=nudge_field, watch=["run/tree.json"])
    case("re-runs", "field.safetensors replaced by hand, then plan (visibility made from the old field)",
         ["plan", "--run", R, "--data", D, "--overwrite"], prepare=nudge_field, watch=["run/actions.json"])
    case("re-runs", "actions.json replaced by hand, then update (execution made from the old plan)",
         ["update", "--run", R, "--data", A], watch=["run/execution.json"],
         prepare=lambda c: (c / "run/actions.json").write_text((c / "run/actions.json").read_text() + " "))
    # the plan unchanged, what it was made from replaced: caught through the plan's own record
    case("re-runs", "tree.json replaced by hand, then update (execution from a plan of the old tree)",
         ["update", "--run", R, "--data", A], watch=["run/execution.json"],
         prepare=lambda c: (c / "run/tree.json").write_text((c / "run/tree.json").read_text() + " "))
    case("re-runs", "tree.json replaced by hand, then eval (execution from a plan of the old tree)",
         ["eval", "--run", R, "--data", A, "--views", "2", "--trials", "1"], watch=["run/execution.json"],
         prepare=lambda c: (c / "run/tree.json").write_text((c / "run/tree.json").read_text() + " "))
    return out


def with_flag(args, flag, value):
    """`args` with `flag` set to `value` (replaced where present), as `--flag=value` so that a
    negative value is not read as a flag."""
    out, skip = [], False
    for k, a in enumerate(args):
        if skip:
            skip = False
            continue
        if a == flag:
            skip = True
            continue
        out.append(a)
    return out + [f"{flag}={value}"]


def blank_masks(data):
    """Every mask image replaced by one with no label (all zeros, same size)."""
    import zlib
    doc = json.loads((data / "transforms.json").read_text())
    w, h = doc["w"], doc["h"]
    raw = b"".join(b"\x00" + b"\x00\x00" * w for _ in range(h))

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
    for p in (data / "masks").rglob("*.png"):
        p.write_bytes(png)


def nan_field(c):
    p = c / "run/field.safetensors"
    b = bytearray(p.read_bytes())
    n = struct.unpack("<Q", b[:8])[0]
    start = 8 + n
    for i in range(start, min(len(b), start + 4 * 5000), 4):
        b[i:i + 4] = struct.pack("<f", float("nan"))
    p.write_bytes(bytes(b))


def nudge_field(c):
    """Another valid field in place of the run's, as a copy from another run would be: its last
    value one unit in the last place away."""
    path = c / "run/field.safetensors"
    data = bytearray(path.read_bytes())
    data[-4] ^= 1
    path.write_bytes(bytes(data))


def refit(c):
    rc, _, err, _ = run(BINARY, ["fit", "--data", str(c / "data"), "--out", str(c / "run"), "--iters", "5",
                                 "--voxel", "0.01", "--feature-dim", "2", "--overwrite"], ROOT, 300)
    if rc != 0:
        raise RuntimeError(err)


BINARY = None
FIRST_RUN = (
    'The first run (2026-12-20, 253 cases) found 1 hang (`render --scene /dev/zero` read the '
    'device forever), 1 damaged output (`demo --fit-iters 0` rendered a dataset before refusing), '
    "26 silent acceptances (and 5 verdicts that were the harness's own mistakes, corrected); all "
    'were fixed the same day (only regular files '
    'are read; safetensors shapes and dtypes checked against their data; `fit --out` refuses the '
    "dataset and folders of the user's; fit.json records its dataset, and `visibility --data` and "
    '`eval --before` refuse another; distorted camera models refused; `update`/`eval` refuse more '
    'views than the after-dataset has; `render --mask-noise` above 1, unknown tree levels and '
    "actions.json components that are not the sweep's choices refused; `check-data` warns where "
    '`fit` would refuse; `fit` warns about an image named by two frames). Later cases, each a '
    'silent acceptance with the binary before its fix: a field replaced under its points or '
    'visibility, a plan under its execution (`provenance.json`, `3f79891`), and a tree replaced '
    "under an unchanged plan, then `update` or `eval` (the checks follow the records up the "
    'chain, `b6052c8`).'
)


def verdict(case, rc, out, err, before, after, left_output):
    if rc is None:
        return "HANG"
    if rc == 101 or rc < 0 or rc >= 128 or "panicked at" in err:
        return "PANIC"
    changed = [w for w in case["watch"] if before[w] != after[w]]
    if case["expect"] == "bad":
        if rc == 0:
            return "SILENT ACCEPTANCE"
        if changed or left_output:
            return "DAMAGED OUTPUT"
        return "clean error"
    if case["expect"] == "warn":
        if rc == 0:
            return "warned" if "warning" in (out + err).lower() else "SILENT ACCEPTANCE"
        return "clean error" if not changed else "DAMAGED OUTPUT"
    if rc != 0:
        return "WRONG REFUSAL"
    return "accepted"


def commit():
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def first_line(err):
    lines = [l.strip() for l in err.strip().splitlines() if l.strip()]
    errors = [l for l in lines if l.startswith("error")]
    text = (errors or lines or [""])[0]
    return text.replace("|", "\\|")[:160]


def main():
    global BINARY
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default=str(ROOT / "target/release/ingrid-gpu"))
    ap.add_argument("--work", default="/tmp/ingrid-reliability")
    ap.add_argument("--out", default=str(ROOT / "docs/reliability.md"))
    ap.add_argument("--only", default=None)
    a = ap.parse_args()
    BINARY = Path(a.bin).resolve()
    work = Path(a.work)
    base = work / "base"
    build_fixtures(BINARY, base)
    all_cases = [c for c in cases() if a.only is None or a.only in c["group"] + ": " + c["what"]]
    rows = []
    for k, case in enumerate(all_cases, 1):
        c = work / f"case{k:03d}"
        if c.exists():
            subprocess.run(["chmod", "-R", "u+w", str(c)])
            shutil.rmtree(c)
        c.mkdir(parents=True)
        for name in ("data", "run", "after", "other"):
            shutil.copytree(base / name, c / name)
        prep = case["prepare"]
        if prep == "kill":
            kill_fit_midway(BINARY, c)
        elif prep is not None:
            prep(c)
        args = [x.format(c=c) for x in case["args"]]
        outputs = [args[i + 1] for i, x in enumerate(args[:-1]) if x == "--out"]
        existed = {o: Path(o).exists() for o in outputs}
        before = {w: digest(c / w) for w in case["watch"]}
        rc, out, err, seconds = run(BINARY, args, ROOT, case["timeout"])
        after = {w: digest(c / w) for w in case["watch"]}
        left = [o for o in outputs if not existed[o] and Path(o).exists()] if rc not in (0, None) else []
        v = verdict(case, rc, out, err, before, after, left)
        shown = " ".join(x.replace(str(c), "C") for x in args)
        message = (first_line(err) if rc != 0 else first_line(out)).replace(str(c), "C")
        rows.append((case["group"], case["what"], shown, rc, v, message, ", ".join(Path(o).name for o in left)))
        print(f"{k:3d} {v:18s} rc={rc} {case['group']}: {case['what']} ({seconds:.1f} s)", flush=True)
        subprocess.run(["chmod", "-R", "u+w", str(c)])
        shutil.rmtree(c, ignore_errors=True)
    counts = {}
    for r in rows:
        counts[r[4]] = counts.get(r[4], 0) + 1
    lines = [
        "# Reliability sweep",
        "",
        "Bad inputs and faults against every command of `ingrid-gpu` (issue 16), made and run by",
        "`python3 tools/reliability_sweep.py` (its docstring says how each verdict is decided). `C` is",
        "the case's own copy of a tiny touching_blocks dataset (`data/`), its fitted run (`run/`, with",
        "points, tree, visibility, actions and execution), the after-dataset (`after/`) and a dataset of",
        "single_mug (`other/`). Each command runs with `--quiet`.",
        "",
        "Totals: " + ", ".join(f"{v} {n}" for v, n in sorted(counts.items())) + f" ({len(rows)} cases), "
        + f"run on {time.strftime('%Y-%m-%d')} with `{BINARY.name}` built from `{commit()}`.",
        "",
        *textwrap.wrap(FIRST_RUN, 96),
        "",
        "| # | group | input | command | exit | verdict | message (first line) | output left |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k, (g, what, cmd, rc, v, msg, left) in enumerate(rows, 1):
        v = f"**{v}**" if v in BAD_VERDICTS or v == "WRONG REFUSAL" else v
        lines.append(f"| {k} | {g} | {what} | `{cmd}` | {'timeout' if rc is None else rc} | {v} | {msg} | {left} |")
    Path(a.out).write_text("\n".join(lines) + "\n")
    print(", ".join(f"{v} {n}" for v, n in sorted(counts.items())))
    sys.exit(1 if any(r[4] in BAD_VERDICTS for r in rows) else 0)


if __name__ == "__main__":
    main()
