"""Views held as numpy arrays (a robot's own capture loop) written as a dataset and fitted:
a 6 cm cube on the table, its masks, normals and depth computed here by ray casting."""

import numpy as np
import pytest

import ingrid

SIZE, HALF, FOCAL = 48, 0.03, 52.0  # pixels, the cube's half edge (m), focal length (px)


def look_at(eye):
    """Camera-to-world with OpenGL axes (-Z forward, +Y up) looking at the cube's centre."""
    target = np.array([0.0, 0.0, HALF])
    back = (eye - target) / np.linalg.norm(eye - target)
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, back, eye
    return m


def cast(world_from_camera):
    """Mask, camera-frame normals and planar depth of the cube [-h, h]^2 x [0, 2h]."""
    j, i = np.mgrid[0:SIZE, 0:SIZE] + 0.5
    dirs_cam = np.stack([(i - SIZE / 2) / FOCAL, -(j - SIZE / 2) / FOCAL,
                         -np.ones_like(i)], -1)
    r = world_from_camera[:3, :3]
    dirs = dirs_cam @ r.T
    origin = world_from_camera[:3, 3]
    lo, hi = np.array([-HALF, -HALF, 0.0]), np.array([HALF, HALF, 2 * HALF])
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - origin) / dirs, (hi - origin) / dirs
    t_near = np.minimum(t0, t1).max(-1)
    t_far = np.maximum(t0, t1).min(-1)
    hit = (t_near < t_far) & (t_far > 0)
    axis = np.minimum(t0, t1).argmax(-1)
    normal_world = np.zeros(dirs.shape)
    sign = -np.sign(np.take_along_axis(dirs, axis[..., None], -1))[..., 0]
    np.put_along_axis(normal_world, axis[..., None], sign[..., None], -1)
    normals = np.where(hit[..., None], normal_world @ r, 0.0)
    depth = np.where(hit, t_near, 0.0)  # dirs_cam has z = -1: t is the planar depth
    return hit, normals, depth


def cube_views(n):
    poses, masks, normals, depths = [], [], [], []
    for k in range(n):
        a = 2 * np.pi * k / n
        eye = np.array([0.4 * np.cos(a), 0.4 * np.sin(a), 0.4 + HALF])
        m = look_at(eye)
        hit, nrm, depth = cast(m)
        poses.append(m), masks.append(hit.astype(np.uint16)), normals.append(nrm)
        depths.append(depth)
    images = np.where(np.stack(masks)[..., None] > 0, 200, 90).astype(np.uint8)
    images = np.repeat(images, 3, -1)
    return (images, np.stack(normals), np.stack(masks), np.stack(poses), np.stack(depths))


def write(out, n=14, **changes):
    images, normals, masks, poses, depths = cube_views(n)
    args = dict(images=images, normals=normals,
                masks={"coarse": masks, "mid": masks, "fine": masks},
                world_from_camera=poses, intrinsics=(FOCAL, FOCAL, SIZE / 2, SIZE / 2),
                workspace_min=(-0.1, -0.1, 0.0), workspace_max=(0.1, 0.1, 0.1),
                splits=["eval" if k % 7 == 6 else "train" for k in range(n)],
                depth_m=depths, instances=masks, source={"generator": "test_arrays.py"})
    args.update(changes)
    return ingrid.write_dataset(out, **args)


def test_arrays_become_a_dataset_that_fits(tmp_path):
    data, run = tmp_path / "data", tmp_path / "run"
    assert write(data) == data
    summary = ingrid.check_data(data)
    assert summary["frames_train"] == 12 and summary["frames_eval"] == 2
    fit = ingrid.fit(data, run, iters=300, voxel=0.01, rays=2048, feature_dim=0)
    # a box from 12 views: its silhouette is learnt, its depth within a few centimetres
    assert fit["eval"]["mask_iou"] > 0.7, fit["eval"]
    assert fit["eval"]["depth_l1_m"] < 0.05, fit["eval"]
    assert ingrid.points(run)["points"] > 0
    positions, _ = ingrid.Run(run).points()
    assert np.all(np.abs(positions[:, :2]) < HALF + 0.02)
    assert positions[:, 2].max() < 2 * HALF + 0.02


def test_bad_arrays_raise_naming_the_argument(tmp_path):
    out = tmp_path / "data"
    images, normals, masks, poses, depths = cube_views(2)
    with pytest.raises(ingrid.IngridError, match="normals: shape"):
        write(out, n=2, normals=normals[:, :-1])
    with pytest.raises(ingrid.IngridError, match="masks: keys"):
        write(out, n=2, masks={"coarse": masks})
    scaled = poses.copy()
    scaled[1, :3, :3] *= 2
    with pytest.raises(ingrid.IngridError, match=r"frames\[1\]\.world_from_camera"):
        write(out, n=2, world_from_camera=scaled)
    bad = normals.copy()
    bad[0, 3, 4] = (0.5, 0.0, 0.0)
    with pytest.raises(ingrid.IngridError, match=r"frames\[0\]\.normals: pixel \(4, 3\)"):
        write(out, n=2, normals=bad)
    with pytest.raises(ingrid.IngridError, match="splits"):
        write(out, n=2, splits=["train", "test"])
    with pytest.raises(ingrid.IngridError, match="instances: object ids"):
        write(out, n=2, instances=-masks.astype(np.int64))
    with pytest.raises(ingrid.IngridError, match="workspace"):
        write(out, n=2, workspace_max=(0.1, 0.1, 0.0))
    assert not out.exists()
    write(out, n=2)
    with pytest.raises(ingrid.IngridError, match="overwrite=True"):
        write(out, n=2)
    write(out, n=2, overwrite=True)
