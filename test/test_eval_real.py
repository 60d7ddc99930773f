"""Real-footage scoring: per-camera and fused errors against the reference, swapped views reported,
frames without a usable reference skipped; the command's argument errors; the whole path on the real
footage (slow)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from muc_ros.body import load_body_model
from muc_ros.body.body_io import run_body
from muc_ros.encoder.landmarks.detector import PoseLandmarks
from muc_ros.encoder.landmarks.topology import SMPLX_JOINT_OF_LANDMARK
from muc_ros.eval.real import LIMBS, RealFrame, score_frames, summary
from muc_ros.eval.triangulation import FrameReference
from muc_ros.fusion.symmetry import mirror_pose
from muc_ros.fusion.data import fused_pose_of
from muc_ros.fusion.pipeline import FusionPipeline
from muc_ros.geometry.types import ImageFrame, SmplxParams, ViewEstimate
from real_data import REAL_DIR, REAL_VIDEOS


def _params(pose52):
    p = np.asarray(pose52, np.float32)
    return SmplxParams(body_pose=p[:21].reshape(-1), left_hand_pose=p[21:36].reshape(-1),
                       right_hand_pose=p[36:51].reshape(-1), jaw_pose=p[51])


def _view(cam, params):
    return ViewEstimate(stamp_ns=0, camera_id=cam, frame_id=f"{cam}_optical_frame", params=params,
                        camera_estimate=np.array([0.0, 0.0, 5.0], np.float32),
                        task_tokens=np.zeros((31, 16), np.float32), hand_tokens=np.zeros((2, 16), np.float32))


def test_scores_cameras_and_methods_and_reports_the_swapped_view():
    body = load_body_model()
    rng = np.random.default_rng(0)
    truth = np.zeros((52, 3))
    truth[[0, 1, 3, 4, 15, 16, 17, 18]] = rng.normal(0.0, 0.5, (8, 3))
    gt = _params(truth)
    joints = run_body(body, [gt]).joints[0].double().numpy()
    points = np.full((33, 3), np.nan)
    points[LIMBS] = joints[SMPLX_JOINT_OF_LANDMARK[LIMBS]]
    valid = np.zeros(33, bool)
    valid[LIMBS] = True
    swapped = _params(mirror_pose(__import__("torch").tensor(truth, dtype=__import__("torch").float32)).numpy())
    views = {"c0": _view("c0", gt), "c1": _view("c1", gt), "c2": _view("c2", swapped)}
    good = FrameReference(points, valid, np.zeros(33), swapped=["c2"])
    empty = FrameReference(points, np.zeros(33, bool), np.full(33, np.inf))
    frames = [RealFrame(0, 0, views, good), RealFrame(1, 1, views, empty)]
    pipes = {"average": FusionPipeline.create(mode="average", body_model=body)}
    res = score_frames(["c0", "c1", "c2"], frames, pipes, progress=False)
    assert res.frames == [0] and res.skipped == 1
    assert res.errors["c0"][0] < 1.0 and res.errors["c2"][0] > 20.0  # mm
    assert res.errors["best_single_view"][0] == min(res.errors[c][0] for c in ("c0", "c1", "c2"))
    [row] = res.swapped
    assert row["camera"] == "c2" and row["best_unswapped_mm"] < 1.0 and not row["mirrored_back"]
    s = summary(res)
    assert s["best_camera"] in ("c0", "c1") and s["fused_above_best_unswapped"]["average"] == 1


def test_real_eval_arguments_are_checked(tmp_path, capsys):
    from muc_ros.cli.main import main

    args = ["eval", "--real", str(tmp_path)]
    assert main(args) == 2 and "--calibration" in capsys.readouterr().err
    calib = tmp_path / "c.qca.txt"
    calib.write_text("<calibration><cameras/></calibration>")
    assert main(args + ["--calibration", str(calib)]) == 2 and "no video files" in capsys.readouterr().err
    (tmp_path / "cam1.mp4").write_bytes(b"not a video")
    assert main(args + ["--calibration", str(calib)]) == 1  # a calibration without cameras: bad data
    assert "no <cameras><camera>" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.skipif(len(REAL_VIDEOS) < 4, reason=f"real footage not found at {REAL_DIR}")
def test_real_footage_end_to_end(tmp_path):
    out = subprocess.run([sys.executable, "-m", "muc_ros.cli.main", "eval", "--real", str(REAL_DIR), "--calibration",
                          str(REAL_DIR / "calibration" / "Calib.qca.txt"), "--frames", "12", "--quiet",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=1200)
    assert out.returncode == 0, out.stderr[-2000:]
    blob = json.loads((tmp_path / "results.json").read_text())
    assert blob["summary"]["frames_scored"] >= 1 and "jrn+srn" in blob["summary"]["mean_pa_mpjpe_mm"]
    assert (tmp_path / "results.md").read_text().startswith("Real footage")


class _OnePersonDetector:
    """Finds a person in camera 'a' only (landmarks of a standing body's shape, in pixels)."""

    def __init__(self):
        rng = np.random.default_rng(1)
        self.found = PoseLandmarks(image_xy=rng.uniform(100, 300, (33, 2)), image_z=np.zeros(33),
                                   world=rng.normal(0.0, 0.3, (33, 3)), visibility=np.ones(33), presence=np.ones(33),
                                   width=400, height=400)

    def detect(self, camera_id, rgb, parts=True):
        return self.found if camera_id == "a" else None

    def reset(self, camera_id):
        pass

    def close(self):
        pass


def test_the_encoder_keeps_the_landmarks_it_used_for_the_reference():
    """eval --real triangulates the landmarks the encoder used (full-image pixels), one entry per camera that
    found the subject in the last call."""
    from muc_ros.encoder.landmarks.backend import LandmarkEncoder

    detector = _OnePersonDetector()
    encoder = LandmarkEncoder(body_model=load_body_model(), detector=detector, track_subject=False)
    frames = [ImageFrame(0, cam, f"{cam}_optical_frame", np.zeros((400, 400, 3), np.uint8)) for cam in ("a", "b")]
    views = encoder.estimate(frames)
    assert views[0] is not None and views[1] is None
    assert list(encoder.last_landmarks) == ["a"] and encoder.last_landmarks["a"] is detector.found
    detector.found = None
    encoder.estimate(frames)
    assert encoder.last_landmarks == {}
