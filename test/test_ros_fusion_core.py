"""FusionCore (the fusion node without DDS): sync, stamps, partial sets, bad input, outputs, diagnostics."""

from __future__ import annotations

import random
import threading
from typing import List

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from ros_fakes import FakeBodyModel, FakePipeline, fake_view
from visualization_msgs.msg import Marker, MarkerArray

from muc_ros.core.diagnostics import WARN, NodeStats
from muc_ros.core.fusion_core import FusionCore, FusionSettings, set_stamp_ns
from muc_ros.core.params import FUSION_PARAMS, validate_fusion
from muc_ros.geometry.types import BodyMesh, FusedBody, InvalidInput, SmplxParams, ViewEstimate
from muc_ros.ros.fusion_node import body_model_info

MS = 1_000_000
S = 1_000_000_000
CAMS = ["cam0", "cam1", "cam2", "cam3"]
TOPICS = [f"{c}/view_estimate" for c in CAMS]


class Sink:
    def __init__(self):
        self.bodies: List[FusedBody] = []
        self.meshes: List[BodyMesh] = []
        self.marker_bytes: List[bytes] = []

    def fused_body(self, body):
        self.bodies.append(body)

    def mesh(self, mesh):
        self.meshes.append(mesh)

    def markers(self, build):
        self.marker_bytes.append(build())


class BatchingFakePipeline(FakePipeline):
    """FakePipeline with the batched interface: prepare checks, fuse_prepared fuses a batch."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.batches: List[int] = []
        self.with_vertices: List[bool] = []

    def prepare(self, views, reference_camera_id, stamp_ns):
        if stamp_ns == self.invalid_on_stamp:
            raise InvalidInput("no valid view", "no_valid_view")
        return list(views), reference_camera_id, stamp_ns

    def fuse_prepared(self, sets, with_vertices=None):
        self.batches.append(len(sets))
        self.with_vertices.extend(with_vertices or [True] * len(sets))
        return [self.fuse(*s) for s in sets]


def make_core(pipeline=None, batch_size=1, emit_clock=None, fusion_workers=1, live_queue=None, **overrides):
    values = {spec.name: spec.default for spec in FUSION_PARAMS}
    values.update({"view_topics": TOPICS, "min_views": 2})
    values.update(overrides)
    settings = FusionSettings.from_params(validate_fusion(values))
    pipeline = pipeline or FakePipeline()
    pose_body, region, parents = body_model_info(FakeBodyModel())
    warnings = []
    sink = Sink()
    core = FusionCore(settings, pipeline, sink, NodeStats("fusion_node"), lambda k, m: warnings.append((k, m)),
                      pose_body=pose_body, vertex_region=region, parents=parents, batch_size=batch_size,
                      emit_clock=emit_clock, fusion_workers=fusion_workers, live_queue=live_queue)
    return core, sink, pipeline, warnings


def feed_frames(core, frames: int, skip=lambda k, c: False, seed: int = 0, transl=lambda k, c: (0.0, 0.0, 3.0),
                clock_offset_ns: int = 0, restamp=lambda k, c, stamp: stamp, camera=lambda k, c: CAMS[c]):
    """4 cameras at 30 Hz, stamps jittered by up to 3 ms, arriving 1..6 ms later (plus clock_offset_ns on
    the clock); restamp / camera change what a view says. Returns the stamp rows (as the rig took them)."""
    rng = random.Random(seed)
    events, rows = [], []
    for k in range(frames):
        row = {}
        for c, cam in enumerate(CAMS):
            stamp = S + k * 33_333_333 + int(rng.uniform(-3, 3) * MS)
            row[cam] = stamp
            if not skip(k, c):
                events.append((stamp + int(rng.uniform(1, 6) * MS) + clock_offset_ns, c, stamp, transl(k, c), k))
        rows.append(row)
    now = 0
    for arrival, c, stamp, t, k in sorted(events):
        now = arrival
        core.tick(now)
        core.on_view(TOPICS[c], fake_view(camera(k, c), restamp(k, c, stamp), t), now)
    core.tick(now + S)
    return rows


def test_full_sets_carry_the_reference_stamp_and_frame():
    core, sink, pipe, warnings = make_core()
    rows = feed_frames(core, 30)
    assert len(sink.bodies) == 30
    for body, row in zip(sink.bodies, rows):
        assert body.stamp_ns == row["cam0"]
        assert body.frame_id == "cam0_optical"
        assert sorted(body.camera_ids) == CAMS
        assert body.latency_ms > 0
    assert warnings == []


def test_reference_camera_missing_gives_newest_stamp():
    views = [fake_view("cam1", 10), fake_view("cam2", 12)]
    assert set_stamp_ns(views, "cam0") == 12
    assert set_stamp_ns(views, "cam1") == 10


def test_camera_dying_half_way_gives_partial_sets_and_diagnostics():
    core, sink, _, _ = make_core()
    feed_frames(core, 60, skip=lambda k, c: c == 3 and k >= 30)
    assert len(sink.bodies) == 60
    assert [len(b.camera_ids) for b in sink.bodies] == [4] * 30 + [3] * 30
    now = S + 60 * 33_333_333 + 2 * S
    inputs, output, drops = core.report(now)
    assert output.values["partial_sets"] == "30"
    assert output.values["sets_fused"] == "60"
    assert "latency_ms.p50" in output.values and "latency_ms.p95" in output.values
    assert set(inputs.values) == {f"rate_hz.{t}" for t in TOPICS}


def test_silent_camera_is_reported():
    core, sink, _, _ = make_core()
    feed_frames(core, 60, skip=lambda k, c: c == 2)
    inputs, _, _ = core.report(S + 2 * S)
    assert inputs.level == WARN and "cam2/view_estimate" in inputs.message
    assert float(inputs.values["rate_hz.cam0/view_estimate"]) > 10


def test_marker_and_mesh_rates_follow_the_set_stamps():
    core, sink, _, _ = make_core(mesh_rate=15.0, marker_rate=10.0)
    feed_frames(core, 60)
    assert len(sink.meshes) == pytest.approx(30, abs=2)
    assert len(sink.marker_bytes) == pytest.approx(20, abs=2)
    assert {m.stamp_ns for m in sink.meshes} <= {b.stamp_ns for b in sink.bodies}
    arr = deserialize_message(sink.marker_bytes[0], MarkerArray)
    assert [m.type for m in arr.markers][-2:] == [Marker.SPHERE_LIST, Marker.LINE_LIST]
    meshes = [m for m in arr.markers if m.type == Marker.TRIANGLE_LIST]
    assert all(m.header.frame_id == "cam0_optical" for m in arr.markers)
    assert sum(len(m.points) for m in meshes) == 3 * 6 and len({m.id for m in arr.markers}) == len(arr.markers)


def test_outputs_off_at_rate_zero():
    core, sink, _, _ = make_core(mesh_rate=0.0, marker_rate=0.0)
    feed_frames(core, 10)
    assert len(sink.bodies) == 10 and sink.meshes == [] and sink.marker_bytes == []


def test_unknown_camera_and_future_stamp_are_dropped_and_warned_once_per_key():
    core, sink, _, warnings = make_core()
    feed_frames(core, 3)
    for k in range(5):
        assert not core.on_view(TOPICS[1], fake_view("intruder", 10 * S + k), 10 * S)
    assert not core.on_view(TOPICS[0], fake_view("cam0", 20 * S), 10 * S)
    _, _, drops = core.report(10 * S)
    assert drops.values["drops.unknown_camera"] == "5" and drops.values["drops.future_stamp"] == "1"
    assert drops.level == WARN
    assert sum("intruder" in m for _, m in warnings) == 5  # the node's ThrottledLog does the throttling


def test_duplicate_and_backwards_stamps_show_up_as_sync_drops():
    core, sink, _, _ = make_core(camera_ids=CAMS)
    core.on_view(TOPICS[0], fake_view("cam0", S), S)
    assert not core.on_view(TOPICS[0], fake_view("cam0", S), S)
    assert not core.on_view(TOPICS[0], fake_view("cam0", S - MS), S)
    _, _, drops = core.report(S)
    assert drops.values["drops.sync_duplicate_stamp"] == "1"
    assert drops.values["drops.sync_stamp_backwards"] == "1"


def test_fixed_camera_ids_reject_a_swapped_camera():
    core, sink, _, _ = make_core(camera_ids=CAMS)
    assert not core.on_view(TOPICS[0], fake_view("cam1", S), S)
    assert core.on_view(TOPICS[1], fake_view("cam1", S), S)


def test_pipeline_errors_are_counted_and_fusion_goes_on():
    probe, _, _, _ = make_core()
    rows = feed_frames(probe, 12, seed=3)  # same seed, same stamps below
    pipe = FakePipeline(fail_on_stamp=rows[4]["cam0"], invalid_on_stamp=rows[7]["cam0"])
    core, sink, _, warnings = make_core(pipeline=pipe)
    feed_frames(core, 12, seed=3)
    assert len(pipe.calls) == 12 and len(sink.bodies) == 10
    assert [b.stamp_ns for b in sink.bodies] == [r["cam0"] for k, r in enumerate(rows) if k not in (4, 7)]
    _, _, drops = core.report(rows[-1]["cam0"])
    assert drops.values["drops.fusion_error"] == "1"
    assert drops.values["drops.fusion_no_valid_view"] == "1"
    assert any("fake pipeline failure" in m for _, m in warnings)


def test_smoothing_reduces_jitter_and_the_mesh_follows_it():
    rng = np.random.default_rng(0)
    noise = {(k, c): rng.normal(0, 0.02) for k in range(90) for c in range(4)}
    jitter = {}
    for enabled in (False, True):
        core, sink, _, _ = make_core(**{"smoothing.enabled": enabled, "smoothing.beta": 0.0, "mesh_rate": 100.0})
        feed_frames(core, 90, transl=lambda k, c: (noise[k, c], 0.0, 3.0))
        x = np.array([b.params.transl[0] for b in sink.bodies])
        jitter[enabled] = np.std(np.diff(x))
        mesh = {m.stamp_ns: m for m in sink.meshes}
        for body in sink.bodies[-5:]:
            np.testing.assert_allclose(mesh[body.stamp_ns].vertices[0], body.params.transl, atol=1e-5)
    assert jitter[True] < 0.5 * jitter[False]


def test_smoothing_without_a_body_model_is_refused():
    values = {spec.name: spec.default for spec in FUSION_PARAMS}
    values["smoothing.enabled"] = True
    settings = FusionSettings.from_params(validate_fusion(values))
    with pytest.raises(ValueError, match="pose_body"):
        FusionCore(settings, FakePipeline(), Sink(), NodeStats("x"), lambda k, m: None)


def test_reject_counts_invalid_input_reason():
    core, _, _, warnings = make_core()
    core.reject(TOPICS[2], InvalidInput("body_pose: contains NaN or Inf", "not_finite"))
    _, _, drops = core.report(S)
    assert drops.values["drops.not_finite"] == "1"
    assert "NaN" in warnings[-1][1]


@pytest.mark.parametrize("workers", [1, 3])
def test_batched_core_emits_what_the_live_core_emits_in_the_same_order(workers):
    outputs = {}
    for batch in (1, 8):
        clocks = []
        core, sink, pipe, _ = make_core(pipeline=BatchingFakePipeline(), batch_size=batch, emit_clock=clocks.append,
                                        mesh_rate=15.0, marker_rate=10.0, fusion_workers=1 if batch == 1 else workers,
                                        **{"smoothing.enabled": True})
        feed_frames(core, 60, skip=lambda k, c: c == 3 and k >= 30)  # 30 full sets, then 30 partial ones
        if batch > 1 and workers == 1:
            assert len(sink.bodies) == 56 and pipe.batches == [8] * 7  # 4 sets still queued
        core.close()
        core.flush()  # nothing left: a no-op
        _, output, _ = core.report(S + 60 * 33_333_333 + 2 * S)
        outputs[batch] = sink, clocks, {k: output.values[k] for k in ("sets_fused", "partial_sets")}
        if batch > 1:  # the last 4 sets are split over the workers: none fuses them alone while others idle
            assert sorted(pipe.batches) == ([4] if workers == 1 else [2, 2]) + [8] * 7
    (live, live_clocks, live_counts), (batched, batched_clocks, batched_counts) = outputs[1], outputs[8]
    assert len(batched.bodies) == 60 and batched_counts == live_counts == {"sets_fused": "60", "partial_sets": "30"}
    assert batched_clocks == live_clocks  # each set's outputs at the clock its set was completed
    for a, b in zip(live.bodies, batched.bodies):
        assert (a.stamp_ns, a.camera_ids, a.frame_id) == (b.stamp_ns, b.camera_ids, b.frame_id)
        np.testing.assert_array_equal(a.params.transl, b.params.transl)  # smoothed in the same order
    assert [m.stamp_ns for m in live.meshes] == [m.stamp_ns for m in batched.meshes]
    assert live.marker_bytes == batched.marker_bytes


def test_batched_core_drops_bad_sets_alone_and_counts_a_failed_batch_per_set():
    probe, _, _, _ = make_core()
    rows = feed_frames(probe, 12, seed=3)
    pipe = BatchingFakePipeline(fail_on_stamp=rows[1]["cam0"], invalid_on_stamp=rows[7]["cam0"])
    core, sink, _, warnings = make_core(pipeline=pipe, batch_size=4)
    feed_frames(core, 12, seed=3)
    core.flush()
    assert pipe.batches == [4, 4, 3]  # the invalid set never reached a batch
    assert [b.stamp_ns for b in sink.bodies] == [r["cam0"] for k, r in enumerate(rows) if k >= 4 and k != 7]
    _, _, drops = core.report(rows[-1]["cam0"])
    assert drops.values["drops.fusion_error"] == "4" and drops.values["drops.fusion_no_valid_view"] == "1"
    assert any("fake pipeline failure" in m for _, m in warnings)


def test_batching_needs_a_batching_pipeline():
    with pytest.raises(ValueError, match="prepare / fuse_prepared"):
        make_core(batch_size=4)
    with pytest.raises(ValueError, match="batch_size"):
        make_core(pipeline=BatchingFakePipeline(), batch_size=0)
    with pytest.raises(ValueError, match="fusion_workers: got 2, expected 1, or more with batch_size > 1"):
        make_core(pipeline=BatchingFakePipeline(), fusion_workers=2)


class OutlierFakePipeline(FakePipeline):
    """Reports cam3 as an outlier and cam1 as mirrored back in every set that has them."""

    def fuse(self, views, reference_camera_id, stamp_ns):
        out = super().fuse([v for v in views if v.camera_id != "cam3"], reference_camera_id, stamp_ns)
        ids = [v.camera_id for v in views]
        out.masked = {"cam3": "outlier"} if "cam3" in ids else {}
        out.flipped = ["cam1"] if "cam1" in ids else []
        return out


def test_outlier_and_mirrored_views_are_counted_and_outliers_warned():
    core, sink, _, warnings = make_core(OutlierFakePipeline())
    feed_frames(core, 10)
    counters = core.stats.counters
    assert counters["sets_fused"] == 10 and counters["views_masked_outlier"] == 10 and counters["views_flipped"] == 10
    assert all("cam3" not in b.camera_ids for b in sink.bodies)
    assert any(k == "outlier_view" and "cam3" in m for k, m in warnings)


def _cameras_per_set(sink) -> List[int]:
    return [len(b.camera_ids) for b in sink.bodies]


def test_one_far_future_view_does_not_lock_its_camera_out():
    """cam0's view of frame 10 stamped 0.5 s ahead: dropped as a lone outlier, cam0 in the very next set."""
    core, sink, _, warnings = make_core()
    rows = feed_frames(core, 30, restamp=lambda k, c, stamp: stamp + S // 2 if (k, c) == (10, 0) else stamp)
    by_stamp = {b.view_stamps_ns[b.camera_ids.index("cam1")]: b for b in sink.bodies}
    assert "cam0" not in by_stamp[rows[10]["cam1"]].camera_ids
    assert all("cam0" in by_stamp[row["cam1"]].camera_ids for row in rows[11:])
    assert len(sink.bodies) == 30 and _cameras_per_set(sink).count(4) == 29
    _, _, drops = core.report(3 * S)
    assert drops.values["drops.stamp_outlier"] == "1" and "drops.sync_stamp_backwards" not in drops.values
    assert any("did not follow it" in m for _, m in warnings)


def test_one_foreign_camera_id_first_does_not_lock_the_topic_out():
    """The first message on cam0's topic says 'cam9': the topic still learns cam0 and fuses it from the next set."""
    core, sink, _, warnings = make_core()
    feed_frames(core, 30, camera=lambda k, c: "cam9" if (k, c) == (0, 0) else CAMS[c])
    assert len(sink.bodies) == 30 and _cameras_per_set(sink) == [4] * 30
    assert "cam9" in sink.bodies[0].camera_ids and all("cam0" in b.camera_ids for b in sink.bodies[1:])
    _, output, _ = core.report(3 * S)
    assert output.values["camera_id_changes"] == "1"
    assert any("first view said 'cam9', the next ones 'cam0'" in m for _, m in warnings)


def test_a_looped_bag_starts_over_once_per_loop_with_the_wall_clock():
    """Stamps start again (bag play --loop), the clock goes on: every set of every pass is fused."""
    core, sink, _, warnings = make_core(mesh_rate=15.0)
    feed_frames(core, 30)
    first_meshes = len(sink.meshes)
    for loop in (1, 2):
        feed_frames(core, 30, clock_offset_ns=loop * 3 * S)
    _, output, drops = core.report(10 * S)
    assert output.values["time_jumps"] == "2" and "stamps on 'cam" in output.values["last_time_jump"]
    assert len(sink.bodies) >= 88, "a pass lost more than its first set"
    assert len(sink.meshes) >= 3 * first_meshes - 2, "the mesh rate limit did not start over"
    assert sum(k == "time_jump" for k, _ in warnings) == 2


def test_sim_time_going_back_starts_over_once():
    """Clock and stamps both start again (use_sim_time with a looped /clock): one reset per loop."""
    core, sink, _, _ = make_core(**{"smoothing.enabled": True})
    feed_frames(core, 30)
    feed_frames(core, 30)
    _, output, _ = core.report(3 * S)
    assert output.values["time_jumps"] == "1" and len(sink.bodies) >= 58
    assert "clock went back" in output.values["last_time_jump"] or "stamps on" in output.values["last_time_jump"]


class BlockingPipeline(FakePipeline):
    """FakePipeline whose fuse waits for `release` (a fusion slower than the views, for as long as the test says)."""

    def __init__(self):
        super().__init__()
        self.release = threading.Event()
        self.started = threading.Event()

    def fuse(self, views, reference_camera_id, stamp_ns):
        self.started.set()
        assert self.release.wait(10), "the test never released the fusion"
        return super().fuse(views, reference_camera_id, stamp_ns)


def test_live_fusion_sheds_the_oldest_sets_and_leaves_no_backlog():
    """Fusion stalls while 20 sets complete (fusion_queue 3): the 3 newest go out (and the one being fused), the others are
    dropped as overload; afterwards every set goes out again."""
    pipe = BlockingPipeline()
    core, sink, _, warnings = make_core(pipeline=pipe, live_queue=3)
    rows = feed_frames(core, 20)
    assert pipe.started.wait(10)
    pipe.release.set()
    assert core.drain()
    # out go the set the worker was on when it stalled (which one is a matter of thread timing) and the 3 newest
    stamps = [b.stamp_ns for b in sink.bodies]
    assert stamps[-3:] == [rows[k]["cam0"] for k in (17, 18, 19)] and len(stamps) in (3, 4)
    _, _, drops = core.report(3 * S)
    assert int(drops.values["drops.overload"]) == 20 - len(stamps) and any(k == "overload" for k, _ in warnings)
    for k in range(10):  # a fusion that keeps up: nothing more is dropped
        now = 5 * S + k * 33_333_333
        for c, cam in enumerate(CAMS):
            core.on_view(TOPICS[c], fake_view(cam, now), now + MS)
        assert core.drain()
    assert len(sink.bodies) == len(stamps) + 10
    assert drops.values["drops.overload"] == core.report(6 * S)[2].values["drops.overload"]
    core.close()


def test_oversized_views_are_dropped_before_decoding():
    core, _, _, _ = make_core(max_message_size=2048)
    assert core.accept_size(TOPICS[0], 2048) and not core.accept_size(TOPICS[0], 2049)
    _, _, drops = core.report(S)
    assert drops.values["drops.oversized"] == "1"


@pytest.mark.parametrize("batch", [1, 4])
def test_the_fused_body_is_posed_only_for_sets_with_a_mesh_or_markers_due(batch):
    for rates, smoothing in (((15.0, 0.0), False), ((0.0, 10.0), False), ((15.0, 10.0), True), ((0.0, 0.0), False)):
        pipe = BatchingFakePipeline()
        core, sink, _, _ = make_core(pipeline=pipe, batch_size=batch, mesh_rate=rates[0], marker_rate=rates[1],
                                     **{"smoothing.enabled": smoothing})
        feed_frames(core, 24)
        core.close()
        meshed = {m.stamp_ns for m in sink.meshes}
        assert len(sink.bodies) == len(pipe.with_vertices) == 24
        if smoothing:  # the smoothed body is re-posed where needed; the pipeline's pose is never used
            assert not any(pipe.with_vertices) and len(sink.meshes) == 12 and len(sink.marker_bytes) == 8
        elif rates[1]:
            assert sum(pipe.with_vertices) == len(sink.marker_bytes) == 8 and not sink.meshes
        else:
            assert pipe.with_vertices == [b.stamp_ns in meshed for b in sink.bodies]
            assert len(meshed) == (12 if rates[0] else 0) and not sink.marker_bytes


# --- live parameters --------------------------------------------------------------------------

def _live(core, **changes):
    values = validate_fusion({**{s.name: s.default for s in FUSION_PARAMS}, "view_topics": TOPICS, "min_views": 2,
                              **changes})
    core.reconfigure(FusionSettings.from_params(values), values["fusion_mode"])


def test_a_live_change_applies_at_the_next_input_and_keeps_the_held_views():
    core, sink, pipe, warnings = make_core(slop=0.001, max_wait=5.0, min_views=4)
    core.on_view(TOPICS[0], fake_view("cam0", S), S)
    core.on_view(TOPICS[1], fake_view("cam1", S + 5 * MS), S)  # 5 ms apart: no set with a 1 ms slop
    _live(core, slop=0.01, max_wait=5.0, min_views=4, mesh_rate=0.0)
    assert core.settings.slop_ns == MS  # not applied yet: only between sets, at the next input
    core.on_view(TOPICS[2], fake_view("cam2", S + 2 * MS), S)
    core.on_view(TOPICS[3], fake_view("cam3", S + 3 * MS), S)
    assert core.settings.slop_ns == 10 * MS and core.settings.mesh_period_ns is None
    assert [sorted(b.camera_ids) for b in sink.bodies] == [CAMS]  # the held views of cam0, cam1 took part
    assert sink.meshes == []


def test_live_changes_that_cannot_be_used_are_refused_and_change_nothing():
    core, sink, pipe, warnings = make_core()
    before = core.settings
    with pytest.raises(ValueError, match="view_topics, camera_ids: fixed while the node runs"):
        _live(core, view_topics=TOPICS[:2], min_views=2)
    core_without_body, *_ = make_core()
    core_without_body.pose_body = None
    with pytest.raises(ValueError, match="smoothing needs pose_body"):
        _live(core_without_body, **{"smoothing.enabled": True})
    core.tick(S)
    assert core.settings is before


def test_smoothing_and_fusion_mode_switch_on_live():
    core, sink, pipe, warnings = make_core()
    pipe.mode = "average"
    feed_frames(core, 3)
    _live(core, **{"smoothing.enabled": True, "fusion_mode": "jrn"})
    core.tick(2 * S)
    assert core._smoother is not None and pipe.mode == "jrn"


def test_views_with_a_wrong_token_shape_are_counted_as_token_shape():
    from muc_ros.fusion.pipeline import FusionPipeline

    pipeline = FusionPipeline.create(mode="jrn")
    shapes = pipeline.expected_token_shapes

    def view(camera, stamp, task_dim):
        return ViewEstimate(stamp_ns=stamp, camera_id=camera, frame_id=f"{camera}_optical",
                            params=SmplxParams(transl=np.array([0.0, 0.0, 3.0], np.float32)),
                            task_tokens=np.zeros((shapes["task_tokens"][0], task_dim), np.float32),
                            hand_tokens=np.zeros(shapes["hand_tokens"], np.float32))

    core, sink, _, warnings = make_core(pipeline=pipeline, view_topics=TOPICS[:2], min_views=1, max_wait=5.0,
                                        mesh_rate=0.0, marker_rate=0.0)
    good, bad = shapes["task_tokens"][1], shapes["task_tokens"][1] // 2
    core.on_view(TOPICS[0], view("cam0", S, good), S)
    core.on_view(TOPICS[1], view("cam1", S, bad), S)
    core.on_view(TOPICS[0], view("cam0", 2 * S, bad), 2 * S)
    core.on_view(TOPICS[1], view("cam1", 2 * S, bad), 2 * S)
    core.tick(3 * S)
    assert [b.camera_ids for b in sink.bodies] == [["cam0"]]  # cam1 left out of the first set
    drops = core.report(3 * S)[2].values
    assert drops["drops.token_shape"] == "3" and drops["drops.fusion_no_valid_view"] == "1"
    assert any(key.startswith("masked_token_shape") for key, _ in warnings)
