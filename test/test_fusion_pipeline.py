"""FusionPipeline: any number of views, bad views masked and reported, checkpoints checked."""

import dataclasses

import numpy as np
import pytest
import torch
from compare import FUSED_ATOL

from muc_ros.body import load_body_model
from muc_ros.fusion.model import DEFAULT_CHECKPOINT, CheckpointError, ModelConfig, MucFusion, save_checkpoint
from muc_ros.fusion.pipeline import FusionPipeline
from muc_ros.fusion.precision import native_bf16, resolve_precision
from muc_ros.geometry.rotations import geodesic_angle
from muc_ros.geometry.types import InvalidInput
from muc_ros.sim.dataset import generate_samples
from muc_ros.sim.tokens import token_shapes


@pytest.fixture(scope="module")
def body():
    return load_body_model()


@pytest.fixture(scope="module")
def views(body):
    return next(generate_samples(body, 1, 4, seed=21)).views


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    path = str(tmp_path_factory.mktemp("ckpt") / "fusion.pt")
    save_checkpoint(path, MucFusion(ModelConfig()), {"note": "test"}, "done", 0)
    return path


@pytest.fixture(scope="module")
def pipe(body, checkpoint):
    return FusionPipeline.create(checkpoint=checkpoint, body_model=body, encoder_token_shapes=token_shapes())


def test_fuses_four_views_with_normalised_weights(pipe, views, body):
    out = pipe.fuse(views, "cam2", 123)
    fb = out.body
    assert fb.stamp_ns == 123 and fb.reference_camera_id == "cam2" and fb.frame_id == views[2].frame_id
    assert fb.camera_ids == ["cam0", "cam1", "cam2", "cam3"] and fb.fusion_mode == "jrn+srn"
    assert fb.joint_weights.shape == (4, 52) and np.allclose(fb.joint_weights.sum(0), 1.0, atol=1e-5)
    assert fb.betas_weights.shape == (4, 10) and np.allclose(fb.betas_weights.sum(0), 1.0, atol=1e-5)
    assert np.allclose(fb.params.global_orient, views[2].params.global_orient)
    assert np.allclose(fb.params.transl, views[2].params.transl)
    betas = np.stack([v.params.betas for v in views])
    assert np.all(fb.params.betas <= betas.max(0) + 1e-5) and np.all(fb.params.betas >= betas.min(0) - 1e-5)
    assert out.vertices.shape == (body.num_vertices, 3) and out.faces.shape[1] == 3 and not out.masked
    assert fb.latency_ms > 0


def test_one_view_is_returned_as_it_is(pipe, views):
    out = pipe.fuse(views[1:2], "cam1", 5)
    p, v = out.body.params, views[1].params
    for name in ("body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "betas", "expression"):
        assert np.array_equal(getattr(p, name), getattr(v, name)), name


@pytest.mark.parametrize("mode", ["average", "median", "jrn", "jrn+srn"])
def test_nan_views_are_masked_and_reported(body, checkpoint, views, mode):
    pipe = FusionPipeline.create(checkpoint=checkpoint, body_model=body, mode=mode)
    bad = dataclasses.replace(views[0], params=dataclasses.replace(views[0].params, body_pose=np.full(63, np.nan, np.float32)))
    inf = dataclasses.replace(views[3], task_tokens=np.full_like(views[3].task_tokens, np.inf))
    out = pipe.fuse([bad, views[1], views[2], inf], "cam0", 9)
    assert out.masked == {"cam0": "not_finite", "cam3": "not_finite"}
    assert out.body.camera_ids == ["cam1", "cam2"]
    assert out.body.reference_camera_id == "cam1"  # the reference was masked: first valid view by id
    assert np.all(np.isfinite(out.vertices))
    with pytest.raises(InvalidInput, match="no valid view") as info:
        pipe.fuse([bad], "cam0", 9)
    assert info.value.reason == "no_valid_view"
    with pytest.raises(InvalidInput):
        pipe.fuse([], "cam0", 9)


@pytest.mark.parametrize("mode", ["average", "median", "jrn", "jrn+srn"])
def test_fuse_many_gives_each_set_what_fuse_gives_it_alone(body, checkpoint, mode):
    pipe = FusionPipeline.create(checkpoint=checkpoint, body_model=body, mode=mode)
    samples = [s.views for s in generate_samples(body, 3, 4, seed=5)]
    nan = dataclasses.replace(samples[2][1], params=dataclasses.replace(samples[2][1].params,
                                                                        betas=np.full(10, np.nan, np.float32)))
    sets = [(samples[0], "cam1", 10), (samples[1][2:3], "cam0", 20),  # 4 views; 1 view (padded with 3)
            ([samples[2][0], nan, samples[2][3]], "cam3", 30)]        # a NaN view masked: 2 left, padded
    many = pipe.fuse_many(sets)
    assert len(many) == 3
    for (views, ref, stamp), got in zip(sets, many):
        one = pipe.fuse(views, ref, stamp)
        assert (got.body.stamp_ns, got.body.reference_camera_id, got.body.frame_id, got.body.camera_ids, got.masked) \
            == (one.body.stamp_ns, one.body.reference_camera_id, one.body.frame_id, one.body.camera_ids, one.masked)
        for name in ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "betas",
                     "expression", "transl"):
            assert np.allclose(getattr(got.body.params, name), getattr(one.body.params, name), atol=FUSED_ATOL), name
        for name in ("joint_weights", "betas_weights", "expression_weights"):
            assert getattr(got.body, name).shape == getattr(one.body, name).shape == (len(one.body.camera_ids),
                                                                                         getattr(one.body, name).shape[1])
            assert np.allclose(getattr(got.body, name), getattr(one.body, name), atol=FUSED_ATOL), name
        assert np.allclose(got.vertices, one.vertices, atol=FUSED_ATOL)
        assert np.allclose(got.joints, one.joints, atol=FUSED_ATOL)
    assert many[2].masked == {"cam1": "not_finite"} and many[1].body.camera_ids == ["cam2"]
    assert np.array_equal(many[1].body.params.betas, samples[1][2].params.betas)  # one view: itself, padding unseen
    with pytest.raises(InvalidInput, match="no valid view"):
        pipe.fuse_many([sets[0], ([nan], "cam1", 40)])
    assert pipe.fuse_many([]) == []


def test_fuse_prepared_poses_only_the_sets_asked_for(pipe, views):
    sets = [pipe.prepare(views, "cam0", 1), pipe.prepare(views[:2], "cam1", 2)]
    posed, unposed = pipe.fuse_prepared(sets, with_vertices=[True, False])
    assert unposed.vertices is None and unposed.joints is None
    alone = pipe.fuse(views, "cam0", 1)
    assert np.allclose(posed.vertices, alone.vertices, atol=FUSED_ATOL)
    assert np.allclose(posed.joints, alone.joints, atol=FUSED_ATOL)
    assert np.allclose(unposed.body.params.betas, pipe.fuse(views[:2], "cam1", 2).body.params.betas, atol=FUSED_ATOL)


def test_average_mode_is_the_plain_mean(body, views):
    pipe = FusionPipeline.create(mode="average", body_model=body)
    out = pipe.fuse(views[:3], "cam0", 1)
    assert np.allclose(out.body.params.betas, np.mean([v.params.betas for v in views[:3]], 0), atol=1e-6)
    assert np.allclose(out.body.params.body_pose, np.mean([v.params.body_pose for v in views[:3]], 0), atol=1e-6)
    assert pipe.expected_token_shapes == {}


def test_median_mode_shrugs_off_a_gross_view(body, views):
    gross = dataclasses.replace(views[3], params=dataclasses.replace(
        views[3].params, body_pose=(views[3].params.body_pose + 1.5).astype(np.float32)))
    clean = FusionPipeline.create(mode="median", body_model=body).fuse(views[:3], "cam0", 1).body
    median = FusionPipeline.create(mode="median", body_model=body).fuse(views[:3] + [gross], "cam0", 1).body
    average = FusionPipeline.create(mode="average", body_model=body).fuse(views[:3] + [gross], "cam0", 1).body

    def off(body_):
        return float(geodesic_angle(torch.as_tensor(body_.params.body_pose.reshape(21, 3)),
                                    torch.as_tensor(clean.params.body_pose.reshape(21, 3))).mean())

    assert off(median) < 0.3 * off(average)
    assert median.fusion_mode == "median" and median.joint_weights[3].mean() < median.joint_weights[:3].mean()
    assert FusionPipeline.create(mode="median", body_model=body).expected_token_shapes == {}  # no network needed


def test_wrong_token_sizes_are_refused_with_both_sizes(body, checkpoint, views, pipe):
    with pytest.raises(CheckpointError, match=r"\(31, 32\).*\(31, 768\)"):
        FusionPipeline.create(checkpoint=checkpoint, body_model=body,
                              encoder_token_shapes={"task_tokens": (31, 768), "hand_tokens": (2, 768)})
    odd = dataclasses.replace(views[1], task_tokens=np.zeros((31, 768), np.float32))
    out = pipe.fuse([views[0], odd], "cam0", 2)
    assert out.masked == {"cam1": "token_shape"}


def test_unreadable_checkpoints_are_refused(tmp_path, body):
    bad = tmp_path / "x.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="x.pt"):
        FusionPipeline.create(checkpoint=str(bad), body_model=body)
    torch.save({"format": "something/else"}, bad)
    with pytest.raises(CheckpointError, match="not a muc_ros fusion checkpoint"):
        FusionPipeline.create(checkpoint=str(bad), body_model=body)
    with pytest.raises(CheckpointError, match="not found"):
        FusionPipeline.create(checkpoint=str(tmp_path / "missing.pt"), body_model=body)


def test_the_shipped_checkpoint_fits_the_simulated_encoder(body):
    pipe = FusionPipeline.create(body_model=body, encoder_token_shapes=token_shapes(), encoder_name="simulated")
    assert pipe.checkpoint_path == DEFAULT_CHECKPOINT
    assert pipe.expected_token_shapes == token_shapes()


def test_a_view_that_disagrees_everywhere_is_reported_as_an_outlier_not_averaged(pipe, views):
    from muc_ros.fusion.symmetry import mirror_pose

    rng = np.random.default_rng(3)
    wrong = dataclasses.replace(views[0], params=dataclasses.replace(
        views[0].params, body_pose=rng.normal(0.0, 1.5, 63).astype(np.float32)))
    out = pipe.fuse([wrong, *views[1:]], "cam0", 0)
    assert out.masked == {"cam0": "outlier"}
    assert out.body.camera_ids == ["cam1", "cam2", "cam3"] and out.body.joint_weights.shape == (3, 52)
    assert out.body.reference_camera_id == "cam1" and out.body.frame_id == views[1].frame_id  # the reference moved
    pose = views[2].params.body_pose.reshape(21, 3)
    turned = np.concatenate([pose, views[2].params.left_hand_pose.reshape(15, 3),
                             views[2].params.right_hand_pose.reshape(15, 3), views[2].params.jaw_pose[None]])
    mirrored = mirror_pose(torch.as_tensor(turned)).numpy()
    flipped = dataclasses.replace(views[2], params=dataclasses.replace(
        views[2].params, body_pose=mirrored[:21].reshape(-1), left_hand_pose=mirrored[21:36].reshape(-1),
        right_hand_pose=mirrored[36:51].reshape(-1), jaw_pose=mirrored[51]))
    out = pipe.fuse([views[0], views[1], flipped, views[3]], "cam0", 0)
    assert out.flipped == ["cam2"] and not out.masked
    two = pipe.fuse([wrong, views[1]], "cam0", 0)  # no consensus with two views: both fused
    assert not two.masked and two.body.camera_ids == ["cam0", "cam1"]


def test_bfloat16_networks_stay_within_the_stated_tolerance_of_float32(body):
    """network_precision bfloat16 (emulated where the CPU lacks it: same results, only slower): the fused
    body within 0.01 rad of pose, 0.05 of betas / expression, 2 mm of vertices, 0.03 of weights."""
    assert resolve_precision("auto") == ("bfloat16" if native_bf16() else "float32")
    assert resolve_precision("float32") == "float32"
    with pytest.raises(ValueError, match="precision: got 'fp8'"):
        resolve_precision("fp8")
    sets = [(s.views, "cam0", i) for i, s in enumerate(generate_samples(body, 2, 4, seed=12))]
    exact, low = (FusionPipeline.create(body_model=body, precision=p) for p in ("float32", "bfloat16"))
    assert (exact.precision, low.precision) == ("float32", "bfloat16")
    for a, b in zip(exact.fuse_many(sets), low.fuse_many(sets)):
        for name, tol in (("body_pose", 0.01), ("left_hand_pose", 0.01), ("jaw_pose", 0.01), ("betas", 0.05),
                          ("expression", 0.05)):
            assert np.abs(getattr(a.body.params, name) - getattr(b.body.params, name)).max() <= tol, name
        for name in ("joint_weights", "betas_weights", "expression_weights"):
            assert np.abs(getattr(a.body, name) - getattr(b.body, name)).max() <= 0.03, name
        assert np.abs(a.vertices - b.vertices).max() <= 2e-3
        assert not np.array_equal(a.body.params.betas, b.body.params.betas)  # bf16 did run


@pytest.fixture(scope="module")
def stream(body):
    """Four sets of 4 views at 30 Hz stamps (ns), different views each."""
    return [(s.views, "cam0", 1_000_000_000 + k * 33_333_333) for k, s in enumerate(generate_samples(body, 4, 4, seed=8))]


def test_srn_rate_mixes_each_set_with_the_last_srn_logits_of_its_cameras(body, checkpoint, pipe, stream):
    reuse = FusionPipeline.create(checkpoint=checkpoint, body_model=body, srn_rate=10.0, srn_tolerance_s=0.02)
    sets = list(stream)
    sets[2] = (sets[2][0][1:], "cam1", sets[2][2])  # three of the four cameras
    out = [reuse.fuse(*s) for s in sets]
    for k in (0, 3):  # 100 ms apart: the SRN runs on these, as on every set without srn_rate
        assert np.allclose(out[k].body.betas_weights, pipe.fuse(*sets[k]).body.betas_weights, atol=FUSED_ATOL)
    w0 = out[0].body.betas_weights
    assert np.allclose(out[1].body.betas_weights, w0, atol=1e-6)  # same cameras: set 0's weights
    assert np.allclose(out[2].body.betas_weights, w0[1:] / w0[1:].sum(0), atol=1e-6)  # renormalised over 3
    betas1 = np.stack([v.params.betas for v in sets[1][0]])
    assert np.allclose(out[1].body.params.betas, (w0 * betas1).sum(0), atol=1e-5)  # its own views' betas
    assert not np.allclose(out[1].body.betas_weights, pipe.fuse(*sets[1]).body.betas_weights, atol=1e-4)
    # batched, or with the logits no longer cached (fused again): the same fusion. The stamps start
    # again (before the last SRN set): set 0 runs the SRN again
    prepared = [reuse.prepare(*s) for s in sets]
    assert [p.srn_source is None for p in prepared] == [True, False, False, True]
    reuse._srn_cache.clear()
    late = reuse.fuse_prepared(prepared[1:3])  # set 0's logits are not cached: its SRN runs again, not output
    assert len(late) == 2 and reuse._srn_cache
    for got, want in zip(late + reuse.fuse_prepared(prepared[3:]), out[1:]):
        assert np.allclose(got.body.betas_weights, want.body.betas_weights, atol=FUSED_ATOL)
        assert np.allclose(got.body.params.expression, want.body.params.expression, atol=FUSED_ATOL)


def test_srn_rate_runs_the_srn_once_per_period_and_for_new_cameras(body, checkpoint, stream, monkeypatch):
    pipe = FusionPipeline.create(checkpoint=checkpoint, body_model=body, srn_rate=10.0, srn_tolerance_s=0.02)
    runs = []
    logits = pipe.model.srn.logits
    monkeypatch.setattr(pipe.model.srn, "logits", lambda maps, *a: runs.append(len(maps)) or logits(maps, *a))
    for s in stream * 2:  # one set at a time, as the node fuses them; the stamps start again once
        pipe.fuse(*s)
    assert runs == [1, 1, 1, 1]  # sets 0 and 3 of each pass; the others mix cached logits
    (views, _, t), (views2, _, t2) = stream[:2]
    first = pipe.prepare(views[:2], "cam0", t + 10**9)
    assert first.srn_source is None
    assert pipe.prepare(views2[:2], "cam0", t2 + 10**9).srn_source is first
    assert pipe.prepare(views2, "cam0", t2 + 10**9).srn_source is None  # cam2 and cam3 have no logits yet
    with pytest.raises(ValueError, match="srn_rate: got -1"):
        FusionPipeline.create(body_model=body, srn_rate=-1)
