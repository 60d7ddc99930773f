"""UV vertex-normal maps: shapes, values, batching, gradients, and a user-supplied UV .obj."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from muc_ros.body import load_body_model
from muc_ros.body.uv import UVLayoutError, UVNormalMapper, rasterize_uv, read_uv_obj, vertex_normals
from muc_ros.geometry.rotations import axis_angle_to_matrix


@pytest.fixture(scope="module")
def model():
    return load_body_model()


@pytest.fixture(scope="module")
def mapper(model):
    return UVNormalMapper.from_model(model)


def _posed(model, batch, seed=0):
    g = torch.Generator().manual_seed(seed)
    return model(body_pose=(torch.rand(batch, 63, generator=g) - 0.5) * 0.6,
                 global_orient=(torch.rand(batch, 3, generator=g) - 0.5)).vertices


def test_shapes_values_and_masks(model, mapper):
    maps = mapper(_posed(model, 3))
    assert maps.body.shape == (3, 3, 64, 64) and maps.face.shape == (3, 3, 32, 32)
    norm = maps.body.norm(dim=1)
    assert torch.allclose(norm[:, maps.body_mask], torch.ones(1), atol=1e-4)
    assert torch.all(norm[:, ~maps.body_mask] == 0)
    assert maps.body_mask.float().mean() > 0.8 and maps.face_mask.float().mean() > 0.95


def test_batch_items_are_independent(model, mapper):
    verts = _posed(model, 4)
    whole = mapper(verts)
    for b in range(4):
        one = mapper(verts[b:b + 1])
        assert torch.allclose(whole.body[b], one.body[0], atol=1e-6)
        assert torch.allclose(whole.face[b], one.face[0], atol=1e-6)


def test_rotating_the_body_rotates_the_normals(model, mapper):
    verts = _posed(model, 1)
    rot = axis_angle_to_matrix(torch.tensor([0.3, -1.1, 0.4]))
    a, b = mapper(verts), mapper(verts @ rot.T)
    rotated = torch.einsum("ij,bjuv->biuv", rot, a.body)
    assert torch.allclose(rotated, b.body, atol=1e-4)


def test_face_crop_sees_the_face(model, mapper):
    """The face looks along +z in the rest pose: the crop's normals mostly point forward."""
    maps = mapper(model().vertices)
    face_z = maps.face[0, 2][maps.face_mask].mean()
    body_z = maps.body[0, 2][maps.body_mask].mean()
    assert face_z > 0.45 and face_z > body_z + 0.3


def test_differentiable_wrt_vertices(model):
    small = UVNormalMapper.from_model(model, size=16, face_size=8).double()
    verts = model.v_template.double()[None].clone().requires_grad_(True)
    w = torch.randn(1, 3, 16, 16, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    loss = (small(verts).body * w).sum()
    (grad,) = torch.autograd.grad(loss, verts)
    assert torch.isfinite(grad).all() and grad.abs().sum() > 0
    vid = int(grad.norm(dim=-1).argmax())
    step = torch.zeros_like(verts)
    step[0, vid, 0] = 1e-6
    numeric = ((small(verts + step).body * w).sum() - (small(verts - step).body * w).sum()) / 2e-6
    assert abs(numeric.item() - grad[0, vid, 0].item()) < 1e-4 * max(1.0, abs(numeric.item()))


def test_rasterize_covers_a_square():
    vt = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    texel, fid, bary = rasterize_uv(vt, np.array([[0, 1, 2], [0, 2, 3]]), 8)
    assert np.array_equal(texel, np.arange(64)) and set(fid) == {0, 1}
    assert np.allclose(bary.sum(1), 1) and bary.min() >= -1e-9


def _write_obj(path, model):
    vt, ft, f = model.vt.numpy(), model.ft.numpy() + 1, model.faces.numpy() + 1
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in model.v_template.numpy()]
    lines += [f"vt {u:.9f} {v:.9f}" for u, v in vt]
    # a quad-free obj in v/vt form, and one face in v/vt/vn form
    lines += [f"f {a}/{ta} {b}/{tb} {c}/{tc}" for (a, b, c), (ta, tb, tc) in zip(f[1:], ft[1:])]
    lines.insert(len(lines) - len(f) + 1, f"f {f[0][0]}/{ft[0][0]}/1 {f[0][1]}/{ft[0][1]}/1 {f[0][2]}/{ft[0][2]}/1")
    path.write_text("\n".join(lines) + "\n")


def test_user_obj_layout_gives_the_same_maps(tmp_path, model, mapper):
    obj = tmp_path / "smplx_uv.obj"
    _write_obj(obj, model)
    from_obj = UVNormalMapper.from_model(model, uv_obj=str(obj))
    verts = _posed(model, 2, seed=3)
    a, b = mapper(verts), from_obj(verts)
    assert torch.equal(a.body_mask, b.body_mask)
    assert torch.allclose(a.body, b.body, atol=1e-4) and torch.allclose(a.face, b.face, atol=1e-3)


def test_bad_obj_files(tmp_path, model):
    with pytest.raises(UVLayoutError, match="UV .obj not found: .*nothing.obj"):
        UVNormalMapper.from_model(model, uv_obj=str(tmp_path / "nothing.obj"))
    no_vt = tmp_path / "no_vt.obj"
    no_vt.write_text("v 0 0 0\nf 1 2 3\n")
    with pytest.raises(UVLayoutError, match="has no v/vt indices"):
        read_uv_obj(str(no_vt))
    far = tmp_path / "far.obj"
    far.write_text("vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 20000/3\n")
    with pytest.raises(UVLayoutError, match="a face uses vertex 20000, expected 1..10475"):
        read_uv_obj(str(far), 10475)


def test_vertex_normals_of_a_tetrahedron_point_outward():
    v = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]])
    f = torch.tensor([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    n = vertex_normals(v, f)[0]
    centre = v[0].mean(0)
    assert torch.all(((v[0] - centre) * n).sum(1) > 0)
    assert torch.allclose(n.norm(dim=1), torch.ones(4))


def test_wrong_vertex_count_is_refused(mapper):
    with pytest.raises(ValueError, match="vertices: got 100 per mesh, expected 10475"):
        mapper(torch.zeros(1, 100, 3))
    with pytest.raises(ValueError, match=r"vertices: got shape \(10475, 3\), expected \(B, V, 3\)"):
        mapper(torch.zeros(10475, 3))
