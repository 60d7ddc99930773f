"""Benchmark of the "landmarks" encoder backend: per-image latency split into landmarks (MediaPipe
Holistic: pose, hands, face mesh), fitting (Levenberg-Marquardt: body with translation, both hands,
jaw and expression) and message (boxes, tokens, ViewEstimate, muc_msgs message), on a rendered
480 x 640 image of the embedded body 2 m from the camera, arms out, fingers half curled (MediaPipe
finds its hands and face there).

Baselines measured in the same run: the body fit against 100 Adam steps on the same cost (the
"few optimiser steps" alternative), Holistic against the pose-only solution, and the whole image
against MediaPipe alone.

Real footage (../shared/real, when it is there): the whole backend (person detector every 10th
frame, subject tracked, landmarks on its region, fits, message) on the 4 cameras at 544 x 960
(cam01 also at 1088 x 1920), in CPU time of this process per image (all of MediaPipe's threads, 1
torch thread), in its default video mode (landmark model on every LANDMARK_EVERY-th image, optical
flow between, hands and face on every PARTS_EVERY-th model run) against every model on every
image, with the share of the landmark models, the person detector, the flow and the fits; and the
accuracy that costs: each camera's 2D pose landmarks against the projection of the same landmark
triangulated, with the rig's calibration, from the other three cameras' every-image landmarks
(the calibration is used by this benchmark only).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np
import torch

from muc_ros.eval.timing import BenchRow, time_ms

GROUP = "landmarks"
ADAM_STEPS = 100
REAL_SIZE = (544, 960)  # width, height: the real footage at half its resolution
WARM_UP = 5  # frames per camera before the real-footage timing starts


def _adam_fit(fitter, target, steps: int) -> torch.Tensor:
    """Baseline: minimise the fitter's own cost with Adam over axis-angle parameters."""
    from muc_ros.encoder.landmarks.fitting import FitState
    from muc_ros.geometry.rotations import axis_angle_to_matrix

    init = fitter.initial_state(target)
    rot = torch.zeros(init.local_rotations.shape[0], 22, 3, requires_grad=True)
    offset, log_scale, transl = (t.clone().requires_grad_(True) for t in (init.offset, init.log_scale, init.transl))
    opt = torch.optim.Adam([rot, offset, log_scale, transl], lr=0.03)
    for _ in range(steps):
        state = FitState(init.local_rotations @ axis_angle_to_matrix(rot), offset, log_scale, transl)
        residuals, _, _ = fitter.evaluate(state, target, jacobian=False)
        loss = (residuals * residuals).sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return loss.detach()


def real_video(name: str = "cam01.mp4") -> Optional[Path]:
    """../shared/real/pose2sim_multiperson/videos/<name> from the nearest folder above the package."""
    for folder in Path(__file__).resolve().parents:
        candidate = folder / "shared" / "real" / "pose2sim_multiperson" / "videos" / name
        if candidate.is_file():
            return candidate
    return None


def _read_frames(path: Path, frames: int, size: Tuple[int, int]) -> List[np.ndarray]:
    """The first `frames` frames of a video, RGB, resized to size (width, height)."""
    import cv2

    capture = cv2.VideoCapture(str(path))
    out = []
    for _ in range(frames):
        ok, bgr = capture.read()
        if not ok:
            break
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        out.append(rgb if rgb.shape[1::-1] == size else cv2.resize(rgb, size, interpolation=cv2.INTER_AREA))
    capture.release()
    return out


def _run_backend(cameras: List[List[np.ndarray]], landmark_every: int, parts_every: int
                 ) -> Tuple[float, Dict[str, float], List[List[Optional[np.ndarray]]], int]:
    """The landmarks backend on every camera's frames (60 fps stamps, video mode, subject tracked).
    -> (CPU ms per image after WARM_UP frames per camera, ms per image of each part, the 2D
    landmarks (33, 2) it fitted per camera and frame (None: no estimate), estimates made)."""
    from muc_ros.encoder.landmarks.backend import LandmarkEncoder
    from muc_ros.geometry.types import ImageFrame

    encoder = LandmarkEncoder(landmark_every=landmark_every, parts_every=parts_every)
    spent = {"landmark model": 0.0, "person detector": 0.0, "optical flow": 0.0}
    for part, owner, method in (("landmark model", encoder.detector, "detect"),
                                ("person detector", encoder.people, "detect"), ("optical flow", encoder.flow, "track")):
        def timed(*args, _call=getattr(owner, method), _part=part, **kwargs):
            t0 = time.process_time()
            try:
                return _call(*args, **kwargs)
            finally:
                spent[_part] += time.process_time() - t0
        setattr(owner, method, timed)
    seen: Dict[Tuple[str, int], np.ndarray] = {}
    landmarks_of = encoder._landmarks

    def kept(frame):
        found = landmarks_of(frame)
        if found is not None:
            seen[(frame.camera_id, frame.stamp_ns)] = found.image_xy.copy()
        return found
    encoder._landmarks = kept
    frames = len(cameras[0])
    made, cpu = 0, 0.0
    for f in range(frames):
        if f == WARM_UP:
            cpu, made = time.process_time(), 0
            spent = dict.fromkeys(spent, 0.0)
        for c, images in enumerate(cameras):
            stamp = f * 16_666_667
            made += encoder.estimate([ImageFrame(stamp, f"cam{c}", "f", images[f])])[0] is not None
    images = (frames - WARM_UP) * len(cameras)
    total = 1e3 * (time.process_time() - cpu) / images
    encoder.close()
    points = [[seen.get((f"cam{c}", f * 16_666_667)) for f in range(frames)] for c in range(len(cameras))]
    return total, {k: 1e3 * v / images for k, v in spent.items()}, points, made


def _loo_errors(calibrations, reference: List[List[Optional[np.ndarray]]],
                tested: List[List[Optional[np.ndarray]]]) -> np.ndarray:
    """Pixel distances between each camera's tested 2D landmarks and the projection of the same
    landmark triangulated (DLT on undistorted rays) from the reference landmarks of the other
    cameras, where at least two of those saw the person."""
    from muc_ros.geometry.calibration import undistort_points

    cams = len(calibrations)
    poses = [np.linalg.inv(c.world_T_camera)[:3] for c in calibrations]
    errors = []
    for f in range(len(reference[0])):
        rays = [None if reference[c][f] is None else undistort_points(calibrations[c], reference[c][f])
                for c in range(cams)]
        for c in range(cams):
            others = [o for o in range(cams) if o != c and rays[o] is not None]
            if tested[c][f] is None or len(others) < 2:
                continue
            seen = undistort_points(calibrations[c], tested[c][f])
            for i in range(len(seen)):
                rows = []
                for o in others:
                    rows += [rays[o][i, 0] * poses[o][2] - poses[o][0], rays[o][i, 1] * poses[o][2] - poses[o][1]]
                x = np.linalg.svd(np.array(rows))[2][-1]
                q = poses[c] @ (x / x[3])
                errors.append(calibrations[c].K[0, 0] * np.linalg.norm(q[:2] / q[2] - seen[i]))
    return np.array(errors)


def _real_rows(first: Path, frames: int, baseline_ms: float) -> List[BenchRow]:
    """CPU time per image of the whole landmarks backend on the real footage, where it goes, and
    what the optical flow between runs of the landmark model costs in accuracy."""
    from muc_ros.encoder.landmarks.backend import LANDMARK_EVERY, PARTS_EVERY
    from muc_ros.geometry.calibration import read_calibration

    videos = sorted(first.parent.glob("cam*.mp4"))
    calibration = first.parents[1] / "calibration" / "Calib.qca.txt"
    calibrations = [c.scaled_to(*REAL_SIZE) for c in read_calibration(calibration)]
    cameras = [_read_frames(v, frames, REAL_SIZE) for v in videos]
    frames = min(len(c) for c in cameras)
    cameras = [c[:frames] for c in cameras]
    every_ms, _, every_points, every_made = _run_backend(cameras, 1, 1)
    total, shares, points, made = _run_backend(cameras, LANDMARK_EVERY, PARTS_EVERY)
    large_ms, _, _, _ = _run_backend([_read_frames(first, frames, (2 * REAL_SIZE[0], 2 * REAL_SIZE[1]))],
                                     LANDMARK_EVERY, PARTS_EVERY)
    every_error = _loo_errors(calibrations, every_points, every_points)
    error = _loo_errors(calibrations, every_points, points)
    mode = (f"landmark model on every {LANDMARK_EVERY}nd image (optical flow between), hands and face on every "
            f"{LANDMARK_EVERY * PARTS_EVERY}th image")
    note = (f"real footage ../shared/real, {len(cameras)} cameras x {frames - WARM_UP} frames at 60 fps after "
            f"{WARM_UP} warm-up, video mode, subject tracked, CPU time of the process (all threads, 1 torch thread) "
            f"per image, machine shared; estimates {made} (every-image mode {every_made}) of "
            f"{len(cameras) * (frames - WARM_UP)}")
    size = f"{REAL_SIZE[1]}x{REAL_SIZE[0]}"
    rows = [
        BenchRow(GROUP, f"real {size}: total per image, CPU ({mode})", total, "ms", every_ms,
                 "every model on every image", target="<= 33 ms", note=note),
        BenchRow(GROUP, f"real {size}: total per image, CPU (every model on every image)", every_ms, "ms",
                 baseline_ms, "rendered 480x640 total", note=note),
    ]
    rows += [BenchRow(GROUP, f"real {size}: {part} per image", ms, "ms", total, "total", note=note)
             for part, ms in shares.items()]
    rows.append(BenchRow(GROUP, f"real {size}: fits, tokens, message per image", total - sum(shares.values()), "ms",
                         total, "total", note=note))
    rows.append(BenchRow(GROUP, f"real {2 * REAL_SIZE[1]}x{2 * REAL_SIZE[0]}: total per image, CPU, cam01",
                         large_ms, "ms", total, size, note=note))
    accuracy = ("pose landmarks against their triangulation from the other 3 calibrated cameras' every-image "
                f"landmarks, pixels at {size}; {len(error)} landmark observations")
    rows += [BenchRow(GROUP, f"real {size}: landmarks vs calibrated triangulation, {stat} ({mode})",
                      float(fn(error)), "px", float(fn(every_error)), "every model on every image", note=accuracy)
             for stat, fn in (("median", np.median), ("90th percentile", lambda e: np.percentile(e, 90)))]
    return rows


def run(quick: bool) -> List[BenchRow]:
    from muc_ros.bag.convert import view_to_msg
    from muc_ros.body import load_body_model
    from muc_ros.body.body_io import run_body
    from muc_ros.encoder.landmarks.detector import MediaPipeDetector
    from muc_ros.encoder.landmarks.estimator import LandmarkEstimator, ViewInput
    from muc_ros.encoder.landmarks.parts import PartFitter
    from muc_ros.geometry.types import SmplxParams
    from muc_ros.sim.render import face_colours, render_view

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        repeats = 6 if quick else 50
        model = load_body_model()
        width, height = 480, 640
        focal = 0.5 * width / np.tan(np.deg2rad(25.0))
        k = np.array([[focal, 0, width / 2], [0, focal, height / 2], [0, 0, 1.0]])
        pose = np.zeros((21, 3), np.float32)
        step_arms_forward = {16: (0, -0.8, -0.6), 17: (0, 0.8, 0.6), 1: (-0.4, 0, 0), 2: (0.3, 0, 0), 5: (0.4, 0, 0)}
        for joint, value in step_arms_forward.items():  # body joint number -> axis-angle
            pose[joint - 1] = value
        curl = np.zeros((5, 3, 3), np.float32)
        curl[:4, :, 2] = 0.5 * np.array([1.4, 1.6, 1.0])
        rest = run_body(model, [SmplxParams()]).skinned_joints[0, 0].numpy()
        params = SmplxParams(global_orient=np.array([np.pi, 0, 0], np.float32), body_pose=pose.reshape(63),
                             left_hand_pose=-curl.reshape(45), right_hand_pose=curl.reshape(45),
                             transl=(np.array([0.0, -0.3, 2.0]) - rest).astype(np.float32))
        mesh = run_body(model, [params]).vertices[0].numpy()
        faces = model.faces.numpy()
        image = render_view(mesh, faces, k, (width, height), face_colours(faces, model.vertex_region.numpy()))

        detector = MediaPipeDetector("holistic", static_image_mode=False)
        pose_only = MediaPipeDetector("pose", static_image_mode=False)
        landmarks = detector.detect("cam0", image)
        if landmarks is None:
            raise RuntimeError("MediaPipe found no person in the benchmark image")
        found = [name for name in ("left_hand", "right_hand", "face") if getattr(landmarks, name) is not None]
        estimator = LandmarkEstimator(model, intrinsics={"cam0": (focal, focal, width / 2, height / 2)})
        view = ViewInput(0, "cam0", "cam0_optical_frame", landmarks)
        target = estimator.target([view])
        fitter = estimator.fitter

        t_landmarks = time_ms(lambda: detector.detect("cam0", image), repeats)
        t_pose_only = time_ms(lambda: pose_only.detect("cam0", image), repeats)
        t_fit_cold = time_ms(lambda: fitter.fit(target), repeats)
        cold = fitter.fit(target)
        t_fit_warm = time_ms(lambda: fitter.fit(target, init=cold.state), repeats)
        cpu_fit_cold = time_ms(lambda: fitter.fit(target), repeats, warmup=1, clock=time.process_time)
        t_adam = time_ms(lambda: _adam_fit(fitter, target, ADAM_STEPS), 2 if quick else 10, warmup=1)
        part_input = [("cam0", 0, landmarks.validated())]
        cold_parts = PartFitter(model, warm_start=False)
        t_parts_cold = time_ms(lambda: cold_parts.fit(part_input), repeats)
        part_stamps = iter(range(1, 10**9))
        t_parts_warm = time_ms(
            lambda: estimator.parts.fit([("cam0", next(part_stamps) * 33_000_000, part_input[0][2])]), repeats)
        parts = cold_parts.fit(part_input)[0]
        t_message = time_ms(lambda: view_to_msg(estimator.build(view, cold, 0, False, parts)), repeats)
        estimator.reset()
        stamps = iter(range(1, 10**9))
        t_total = time_ms(lambda: [view_to_msg(e) for e in estimator.estimate(
            [ViewInput(next(stamps) * 33_000_000, "cam0", "f", detector.detect("cam0", image))])], repeats)
        batch = [ViewInput(0, f"cam{i}", "f", landmarks) for i in range(4)]
        cold_estimator = LandmarkEstimator(model, warm_start=False)
        t_batch = time_ms(lambda: cold_estimator.estimate(batch), repeats)
        detector.close()
        pose_only.close()
        video = real_video()
        real = _real_rows(video, 20 if quick else 100, t_total) if video is not None else []
    finally:
        torch.set_num_threads(threads)
    note = (f"1 torch thread, CPU, 480x640 rendered image, MediaPipe tracking mode; found: "
            f"{', '.join(found) or 'no hands or face'}")
    adam = f"Adam x{ADAM_STEPS}"
    body = "body LM"
    return [
        BenchRow(GROUP, "landmarks (MediaPipe Holistic, per image)", t_landmarks, "ms", t_pose_only,
                 "pose solution alone", note=note),
        BenchRow(GROUP, f"fitting body, cold start ({fitter.iterations} LM iterations)", t_fit_cold, "ms", t_adam, adam,
                 note=note),
        BenchRow(GROUP, f"fitting body, warm start ({fitter.warm_iterations} LM iterations)", t_fit_warm, "ms", t_adam,
                 adam, note=note),
        BenchRow(GROUP, "fitting body, cold start, CPU time of this process", cpu_fit_cold, "ms", t_adam, adam,
                 note=note + "; process_time, insensitive to other load"),
        BenchRow(GROUP, "fitting hands + face, cold start", t_parts_cold, "ms", t_fit_cold, body, note=note),
        BenchRow(GROUP, "fitting hands + face, warm start", t_parts_warm, "ms", t_fit_warm, body, note=note),
        BenchRow(GROUP, "fitting in all, warm start (body + hands + face)", t_fit_warm + t_parts_warm, "ms",
                 t_fit_warm, body, target="<= 20 ms", note=note),
        BenchRow(GROUP, "fitting in all, cold start (body + hands + face)", t_fit_cold + t_parts_cold, "ms",
                 t_fit_cold, body, target="<= 20 ms", note=note),
        BenchRow(GROUP, "message (boxes, tokens, ViewEstimate, muc_msgs)", t_message, "ms", note=note),
        BenchRow(GROUP, "total per image (video: tracking + warm fit)", t_total, "ms", t_landmarks, "MediaPipe alone",
                 target="<= 80 ms", note=note),
        BenchRow(GROUP, "4 views fitted in one batch (cold), per view", t_batch / 4, "ms",
                 t_fit_cold + t_parts_cold + t_message, "1 view alone", note=note),
    ] + real
