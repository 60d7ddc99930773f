"""The SMPL-X layer against the smplx library (test-only oracle) on the same model files."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import smplx
import torch

from muc_ros.body import JOINT_NAMES, PARENTS, BodyModel, load_body_model
from muc_ros.body.embedded import embedded_model_path, write_full_size_model
from muc_ros.body.fixed_matmul import KERNEL_ENV, KERNELS, FixedProduct, batch_bucket, fixed_product, pack
from muc_ros.body.lbs import KinematicTree
from muc_ros.geometry.rotations import axis_angle_to_matrix


@pytest.fixture(scope="module")
def embedded_file() -> str:
    return embedded_model_path()


@pytest.fixture(scope="module")
def full_file(tmp_path_factory) -> str:
    """The embedded model with what the official file has and it lacks: dense pose correctives
    and the 300 + 100 component shape space."""
    return write_full_size_model(str(tmp_path_factory.mktemp("smplx") / "SMPLX_NEUTRAL.npz"))


@pytest.fixture(scope="module")
def sparse_file(tmp_path_factory, embedded_file) -> str:
    """Pose correctives that are mostly exact zeros (the layer must not drop them as all-zero)."""
    rng = np.random.default_rng(3)
    data = dict(np.load(embedded_file))
    posedirs = rng.standard_normal(data["posedirs"].shape) * 2e-3
    posedirs[rng.random(posedirs.shape) < 0.9] = 0.0
    data["posedirs"] = posedirs
    path = tmp_path_factory.mktemp("smplx_sparse") / "SMPLX_NEUTRAL.npz"
    np.savez(path, **data)
    return str(path)


def _params(batch: int, dtype, nh: int, nb: int, ne: int, seed: int) -> dict:
    g = torch.Generator().manual_seed(seed)

    def r(*shape, scale=1.0):
        return (torch.rand(*shape, generator=g, dtype=dtype) * 2 - 1) * scale

    return dict(global_orient=r(batch, 3, scale=3.0), body_pose=r(batch, 63, scale=0.8),
                left_hand_pose=r(batch, nh, scale=0.8), right_hand_pose=r(batch, nh, scale=0.8),
                jaw_pose=r(batch, 3, scale=0.4), leye_pose=r(batch, 3, scale=0.3), reye_pose=r(batch, 3, scale=0.3),
                betas=r(batch, nb, scale=2.5), expression=r(batch, ne, scale=2.5), transl=r(batch, 3))


CASES = [  # dtype, tolerance, flat_hand_mean, use_pca, contour, betas, expression, batch
    (torch.float64, 1e-5, True, False, False, 10, 10, 5),
    (torch.float64, 1e-5, False, True, True, 10, 10, 3),
    (torch.float32, 1e-4, True, False, True, 10, 10, 4),
    (torch.float32, 1e-4, False, True, False, 10, 10, 1),
]


@pytest.mark.parametrize("which,dtype,tol,flat,pca,contour,nb,ne,batch",
                         [("embedded",) + c for c in CASES] + [("full",) + c for c in (CASES[0], CASES[2])]
                         + [("sparse",) + CASES[1]])
def test_matches_smplx(request, which, dtype, tol, flat, pca, contour, nb, ne, batch):
    path = request.getfixturevalue(f"{which}_file")
    if which == "full":
        nb, ne = 16, 12  # a shape space of 300 + 100: more than the default 10 + 10
    ours = load_body_model(path, num_betas=nb, num_expression=ne, dtype=dtype, use_pca=pca, num_pca_comps=6,
                           flat_hand_mean=flat, use_face_contour=contour)
    assert ours.has_posedirs == (which != "embedded")
    ref = smplx.SMPLX(path, batch_size=batch, use_pca=pca, num_pca_comps=6, flat_hand_mean=flat,
                      use_face_contour=contour, num_betas=nb, num_expression_coeffs=ne, dtype=dtype)
    for seed in range(2):
        kw = _params(batch, dtype, 6 if pca else 45, nb, ne, seed)
        with torch.no_grad():
            a, b = ref(**kw), ours(**kw)
        assert b.vertices.dtype == dtype and b.joints.shape == a.joints.shape
        assert b.joints.shape[1] == (144 if contour else 127)
        assert (a.vertices - b.vertices).abs().max().item() <= tol
        assert (a.joints - b.joints).abs().max().item() <= tol
        assert torch.equal(b.skinned_joints, b.joints[:, :55])


def test_embedded_matches_smplx_vertex_joints(embedded_file):
    """The smplx library picks 21 joints by SMPL-X vertex id; ours picks the same ids."""
    ref = smplx.SMPLX(embedded_file, batch_size=1, use_pca=False, flat_hand_mean=True)
    ours = load_body_model()
    with torch.no_grad():
        assert torch.allclose(ref().joints[0, 55:76], ours().joints[0, 55:76], atol=1e-6)


def test_api_shapes_and_defaults():
    model = load_body_model()
    assert isinstance(model, BodyModel)
    assert model.num_vertices == 10475 and model.faces.dtype == torch.long and model.faces.shape[1] == 3
    assert model.joint_names == JOINT_NAMES and len(JOINT_NAMES) == 55
    assert model.parents.tolist() == PARENTS
    assert model.vertex_region.shape == (10475,) and set(model.vertex_region.unique().tolist()) == {0, 1, 2, 3}
    out = model()
    assert out.vertices.shape == (1, 10475, 3) and out.joints.shape == (1, 127, 3)
    assert out.skinned_joints.shape == (1, 55, 3) and out.vertices.dtype == torch.float32
    # Omitted arguments are zeros: the rest pose is the template.
    assert torch.allclose(out.vertices[0], model.v_template, atol=1e-6)
    out3 = model(body_pose=torch.zeros(3, 21, 3), transl=torch.ones(3, 3))
    assert out3.vertices.shape == (3, 10475, 3)
    assert torch.allclose(out3.vertices[1] - 1.0, model.v_template, atol=1e-6)


def test_short_betas_are_padded_and_float64_follows():
    model = load_body_model(dtype=torch.float64)
    a = model(betas=torch.tensor([[1.0, -0.5]], dtype=torch.float64))
    b = model(betas=torch.tensor([[1.0, -0.5] + [0.0] * 8], dtype=torch.float64))
    assert a.vertices.dtype == torch.float64 and torch.equal(a.vertices, b.vertices)


@pytest.mark.parametrize("kwargs,needle", [
    (dict(body_pose=torch.zeros(1, 62)), "body_pose: got shape (1, 62), expected (1, 63)"),
    (dict(global_orient=torch.zeros(2, 3), body_pose=torch.zeros(1, 63)),
     "body_pose: got shape (1, 63), expected (2, 63)"),
    (dict(betas=torch.zeros(1, 11)), "betas: got shape (1, 11), expected (1, 10)"),
    (dict(left_hand_pose=torch.zeros(1, 6)), "left_hand_pose: got shape (1, 6), expected (1, 45)"),
    (dict(transl=torch.zeros(1, 2)), "transl: got shape (1, 2), expected (1, 3)"),
])
def test_wrong_parameter_shapes_raise(kwargs, needle):
    model = load_body_model()
    with pytest.raises(ValueError) as err:
        model(**kwargs)
    assert needle in str(err.value)


def test_gradients_reach_pose_and_shape():
    model = load_body_model()
    pose = torch.zeros(2, 63, requires_grad=True)
    betas = torch.zeros(2, 10, requires_grad=True)
    out = model(body_pose=pose, betas=betas)
    out.vertices.square().sum().backward()
    assert torch.isfinite(pose.grad).all() and pose.grad.abs().sum() > 0
    assert betas.grad.abs().sum() > 0


def test_axis_angle_to_matrix_is_a_rotation():
    g = torch.Generator().manual_seed(0)
    rv = torch.cat([torch.randn(50, 3, generator=g, dtype=torch.float64), torch.zeros(1, 3, dtype=torch.float64),
                    1e-7 * torch.ones(1, 3, dtype=torch.float64)])
    r = axis_angle_to_matrix(rv)
    eye = torch.eye(3, dtype=torch.float64).expand_as(r)
    assert torch.allclose(r @ r.transpose(1, 2), eye, atol=1e-12)
    assert torch.allclose(torch.linalg.det(r), torch.ones(len(rv), dtype=torch.float64), atol=1e-12)
    # rotating the axis leaves it unchanged; angle = norm
    axis = rv[:50] / rv[:50].norm(dim=1, keepdim=True)
    assert torch.allclose((r[:50] @ axis[..., None])[..., 0], axis, atol=1e-12)
    cos = (r[:50].diagonal(dim1=1, dim2=2).sum(1) - 1) / 2
    assert torch.allclose(cos, torch.cos(rv[:50].norm(dim=1)), atol=1e-12)


def test_fixed_product_packed_matches_matmul_with_gradients():
    g = torch.Generator().manual_seed(1)
    weight, bias = torch.randn(40, 300, generator=g), torch.randn(300, generator=g)
    packed = pack(weight)
    assert packed is not None, "oneDNN prepacking is the CPU float32 fast path"
    assert pack(weight.double()) is None and pack(weight[:0]) is None
    x = torch.randn(5, 40, generator=g, requires_grad=True)
    got = fixed_product(x, weight, packed, bias)
    assert torch.allclose(got, torch.addmm(bias, x, weight), atol=1e-4)
    (got * torch.arange(300.0)).sum().backward()
    want = (weight.double() * torch.arange(300.0, dtype=torch.float64)).sum(1).expand(5, 40)
    assert (x.grad - want).abs().max() <= 1e-5 * want.abs().max()


@pytest.mark.parametrize("kernel", KERNELS)
def test_float32_gradients_match_float64(full_file, kernel, monkeypatch):
    """Gradients through each float32 product kernel equal those of the float64 (plain matmul) layer."""
    monkeypatch.setenv(KERNEL_ENV, kernel)
    grads = {}
    for dtype in (torch.float32, torch.float64):
        model = load_body_model(full_file, dtype=dtype)
        kw = {k: v.to(dtype) for k, v in _params(2, torch.float64, 45, 10, 10, seed=5).items()}
        leaves = {k: kw[k].requires_grad_() for k in ("body_pose", "betas", "left_hand_pose")}
        out = model(**kw)
        assert model.product_kernels["blend"] == ({2: kernel} if dtype == torch.float32 else {})
        assert model._blend.holds_packed_copy == (dtype == torch.float32 and kernel == "onednn")
        (out.vertices.sin().sum() + out.joints.square().sum()).backward()
        grads[dtype] = {k: v.grad.double() for k, v in leaves.items()}
    for key, want in grads[torch.float64].items():
        assert (grads[torch.float32][key] - want).abs().max() <= 1e-4 * want.abs().max(), key


def test_moving_and_copying_the_model_rebuilds_the_products(full_file, monkeypatch):
    monkeypatch.setenv(KERNEL_ENV, "onednn")
    model = load_body_model(full_file)
    kw = _params(3, torch.float64, 45, 10, 10, seed=7)
    want = model.double()(**kw).vertices
    assert not model._blend.holds_packed_copy and model.dtype == torch.float64
    got = model.float()(**{k: v.float() for k, v in kw.items()}).vertices
    assert model._blend.holds_packed_copy and (got.double() - want).abs().max() <= 1e-4
    copied = copy.deepcopy(model)  # the packed copies have no storage: rebuilt, not copied
    assert copied._blend is not model._blend and copied._blend.weight is copied.blend_dirs
    assert torch.equal(copied(**{k: v.float() for k, v in kw.items()}).vertices, got)


def test_fixed_product_measures_once_per_batch_bucket_and_shape(monkeypatch):
    """auto: the first call of a batch bucket times the kernels; later calls, and other products of the
    same shape, reuse the choice; the packed copy is held only while a bucket runs on it."""
    monkeypatch.delenv(KERNEL_ENV, raising=False)
    g = torch.Generator().manual_seed(2)
    weight, bias = torch.randn(37, 211, generator=g), torch.randn(211, generator=g)  # a shape no other test uses
    first = FixedProduct(weight, bias)
    x = torch.randn(3, 37, generator=g)
    assert torch.allclose(first(x), torch.addmm(bias, x, weight), atol=1e-4)
    assert list(first.kernels) == [4] and first.kernels[4] in KERNELS
    assert first.holds_packed_copy == (first.kernels[4] == "onednn")
    measured = []
    monkeypatch.setattr(FixedProduct, "_measure", lambda self, x: measured.append(len(x)) or "mkl")
    second = FixedProduct(weight.clone(), bias)
    second(x[:1])  # bucket 1: not measured yet
    second(x)      # bucket 4: the first product's choice
    assert measured == [1] and second.kernels == {1: "mkl", 4: first.kernels[4]}
    assert [batch_bucket(n) for n in (1, 2, 3, 4, 5, 16, 17)] == [1, 2, 4, 4, 8, 16, 32]


def test_fixed_product_kernel_pin_is_checked(monkeypatch):
    monkeypatch.setenv(KERNEL_ENV, "blas")
    with pytest.raises(ValueError, match="MUC_ROS_BODY_KERNEL: got 'blas', allowed: auto, onednn, mkl"):
        FixedProduct(torch.ones(2, 2))
    with pytest.raises(ValueError, match="kernel: got 'fast'"):
        FixedProduct(torch.ones(2, 2), kernel="fast")


def test_kinematic_tree_rejects_levels_that_do_not_follow_the_parents():
    with pytest.raises(ValueError, match="joint 2 \\(parent 1\\) at depth 1"):
        KinematicTree([-1, 0, 1], [[0], [1, 2]])
    tree = KinematicTree.of([-1, 0, 1])  # a chain: the third joint turns with both above it
    rot = axis_angle_to_matrix(torch.tensor([[[0.0, 0.0, 0.5], [0.0, 0.0, 0.5], [0.0, 0.0, 0.0]]]))
    posed, glob_r, _ = tree.transforms(rot, torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]]))
    assert torch.allclose(glob_r[0, 2], axis_angle_to_matrix(torch.tensor([0.0, 0.0, 1.0])), atol=1e-6)
    want = torch.tensor([np.cos(0.5) + np.cos(1.0), np.sin(0.5) + np.sin(1.0), 0.0], dtype=torch.float32)
    assert torch.allclose(posed[0, 2], want, atol=1e-6)
