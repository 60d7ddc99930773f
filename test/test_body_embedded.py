"""The embedded procedural body model: layout, anatomy, blendshapes, determinism and caching."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from muc_ros.body import (
    JOINT_NAMES, REGION_BODY, REGION_FACE, REGION_LEFT_HAND, REGION_RIGHT_HAND, load_body_model,
)
from muc_ros.body.embedded import FILE_NAME, embedded_model_path
from muc_ros.body.embedded.build import build_arrays
from muc_ros.body.skeleton import VERTEX_JOINT_IDS

J = {n: i for i, n in enumerate(JOINT_NAMES)}


@pytest.fixture(scope="module")
def model():
    return load_body_model(dtype=torch.float64)


@pytest.fixture(scope="module")
def data():
    return dict(np.load(embedded_model_path()))


def test_layout_is_smplx(data):
    nv = 10475
    assert data["v_template"].shape == (nv, 3) and data["f"].max() == nv - 1 and data["f"].min() == 0
    assert data["shapedirs"].shape == (nv, 3, 20) and data["posedirs"].shape == (nv, 3, 486)
    assert data["J_regressor"].shape == (55, nv) and data["weights"].shape == (nv, 55)
    assert np.allclose(data["J_regressor"].sum(1), 1) and np.allclose(data["weights"].sum(1), 1)
    assert data["weights"].min() >= -1e-12 and data["J_regressor"].min() >= 0
    used = np.zeros(nv, bool)
    used[data["f"].reshape(-1)] = True
    assert used.all(), "every vertex belongs to a face"
    assert data["vt"].min() >= 0 and data["vt"].max() <= 1 and data["ft"].shape == data["f"].shape
    for side in "lr":
        comps = data[f"hands_components{side}"]
        assert np.allclose(comps @ comps.T, np.eye(45), atol=1e-9)


def test_generation_is_deterministic(data):
    """The cached file may have been written on another CPU, whose numpy kernels (AVX2, AVX-512, ...)
    round transcendental functions differently: indices exactly, float64 geometry to 1e-12."""
    again = build_arrays()
    assert sorted(again) == sorted(data)
    for key, value in again.items():
        assert value.shape == data[key].shape and value.dtype == data[key].dtype, key
        if np.issubdtype(value.dtype, np.floating):
            np.testing.assert_allclose(value, data[key], rtol=0, atol=1e-12, err_msg=key)
        else:
            np.testing.assert_array_equal(value, data[key], err_msg=key)


def test_reads_as_a_human(model):
    v = model.v_template.numpy()
    j = model.j_template.numpy()
    height = v[:, 1].max() - v[:, 1].min()
    span = v[:, 0].max() - v[:, 0].min()
    assert 1.6 < height < 1.85 and 0.95 < span / height < 1.1  # T-pose: arm span ~ height
    # head over neck over spine over pelvis over knees over ankles
    ys = [j[J[n], 1] for n in ("head", "neck", "spine3", "spine2", "spine1", "pelvis", "left_knee", "left_ankle")]
    assert ys == sorted(ys, reverse=True)
    # left is +x and the right side mirrors it
    for name in JOINT_NAMES:
        if name.startswith("left_"):
            left, right = j[J[name]], j[J["right_" + name[5:]]]
            assert left[0] > 0 and np.allclose(left * [-1, 1, 1], right, atol=1e-9), name
    # five fingers per hand: 15 joints beyond each wrist, fingertips farther out than the knuckles
    assert all(j[k, 0] > j[J["left_wrist"], 0] for k in range(25, 40))
    # the face looks forward (+z): the nose tip is the front-most head point
    nose = v[VERTEX_JOINT_IDS["nose"]]
    head_pts = v[model.vertex_region.numpy() == REGION_FACE]
    assert nose[2] >= head_pts[:, 2].max() - 1e-9 and abs(nose[0]) < 1e-6


def test_vertex_joint_ids_are_where_smplx_expects_them(model):
    v = model.v_template.numpy()
    j = model.j_template.numpy()
    for side, sgn in (("left", 1), ("right", -1)):
        heel, toe = v[VERTEX_JOINT_IDS[f"{side}_heel"]], v[VERTEX_JOINT_IDS[f"{side}_big_toe"]]
        assert heel[2] < j[J[f"{side}_ankle"], 2] < toe[2]
        assert sgn * v[VERTEX_JOINT_IDS[f"{side}_small_toe"], 0] > sgn * toe[0]
        tip = v[VERTEX_JOINT_IDS[f"{side}_middle"]]
        assert sgn * tip[0] > sgn * j[J[f"{side}_middle3"], 0]
        eye = v[VERTEX_JOINT_IDS[f"{side}_eye"]]
        assert sgn * eye[0] > 0 and eye[2] > j[J[f"{side}_eye_smplhf"], 2]
        ear = v[VERTEX_JOINT_IDS[f"{side}_ear"]]
        assert sgn * ear[0] > 0.07


def test_regions(model):
    region = model.vertex_region.numpy()
    v = model.v_template.numpy()
    assert np.all(v[region == REGION_LEFT_HAND, 0] > 0.6) and np.all(v[region == REGION_RIGHT_HAND, 0] < -0.6)
    face = v[region == REGION_FACE]
    assert face[:, 1].min() > 0.33 and face[:, 2].min() > 0.0
    assert (region == REGION_BODY).sum() > 7000 and (region == REGION_FACE).sum() > 500


def test_shape_blendshapes_change_height_and_girth(model):
    def measure(betas):
        v = model(betas=torch.tensor([betas], dtype=torch.float64)).vertices[0].numpy()
        waist = v[(np.abs(v[:, 1] + 0.05) < 0.01) & (np.abs(v[:, 0]) < 0.2)]
        return v[:, 1].max() - v[:, 1].min(), waist[:, 0].max() - waist[:, 0].min()

    h0, w0 = measure([0.0] * 10)
    h_tall, _ = measure([2.0] + [0.0] * 9)
    _, w_heavy = measure([0.0, 2.0] + [0.0] * 8)
    assert 1.05 < h_tall / h0 < 1.12
    assert 1.1 < w_heavy / w0 < 1.4
    # joints follow the shape: the taller body's head joint is higher
    j0 = model().joints[0, J["head"], 1]
    j1 = model(betas=torch.tensor([[2.0] + [0.0] * 9], dtype=torch.float64)).joints[0, J["head"], 1]
    assert j1 > j0 + 0.02


def test_expressions_move_only_the_face(model):
    region = model.vertex_region.numpy()
    base = model().vertices[0]
    for k in range(10):
        e = torch.zeros(1, 10, dtype=torch.float64)
        e[0, k] = 2.0
        d = (model(expression=e).vertices[0] - base).norm(dim=1).numpy()
        assert d.max() > 0.003, f"expression {k} barely moves"
        assert d[region != REGION_FACE].max() < 1e-12
    jaw_drop = torch.zeros(1, 10, dtype=torch.float64)
    jaw_drop[0, 0] = 2.0
    v = model.v_template.numpy()
    lip = (region == REGION_FACE) & (np.abs(v[:, 0]) < 0.005) & (np.abs(v[:, 1] - 0.372) < 0.006)
    lip = int(np.argmax(np.where(lip, v[:, 2], -9)))
    assert model(expression=jaw_drop).vertices[0, lip, 1] < base[lip, 1] - 0.005


def test_pose_moves_the_right_parts(model):
    pose = torch.zeros(1, 63, dtype=torch.float64)
    pose[0, 3 * (J["left_elbow"] - 1) + 1] = -1.2  # bend the left elbow
    v = model(body_pose=pose).vertices[0].numpy()
    d = np.linalg.norm(v - model.v_template.numpy(), axis=1)
    region = model.vertex_region.numpy()
    assert d[region == REGION_LEFT_HAND].min() > 0.1 and d[region == REGION_RIGHT_HAND].max() < 1e-12
    assert d[region == REGION_FACE].max() < 1e-12


@pytest.mark.graph
def test_cache_is_safe_for_concurrent_first_use(tmp_path):
    env = dict(os.environ, MUC_ROS_CACHE=str(tmp_path))
    code = "from muc_ros.body import load_body_model; m = load_body_model(); print(m.num_vertices, m.path)"
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert all(o.split() == ["10475", str(tmp_path / FILE_NAME)] for o in outs)
    assert os.listdir(tmp_path) == [FILE_NAME]


def test_unwritable_cache_falls_back_to_the_temp_folder(tmp_path, monkeypatch):
    from muc_ros.body import embedded

    blocked = tmp_path / "not_a_folder"
    blocked.write_text("a file where the cache folder should be")
    monkeypatch.setenv("MUC_ROS_CACHE", str(blocked))
    monkeypatch.setattr(embedded.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    path = embedded.embedded_model_path()
    assert path == str(tmp_path / "tmp" / f"muc_ros-{os.getuid()}" / FILE_NAME) and os.path.isfile(path)
