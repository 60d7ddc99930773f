"""Benchmark of the "landmarks" encoder backend: per-image latency split into landmarks (MediaPipe
Holistic: pose, hands, face mesh), fitting (Levenberg-Marquardt: body with translation, both hands,
jaw and expression) and message (boxes, tokens, ViewEstimate, muc_msgs message), on a rendered
480 x 640 image of the embedded body 2 m from the camera, arms out, fingers half curled (MediaPipe
finds its hands and face there).

Baselines measured in the same run: the body fit against 100 Adam steps on the same cost (the
"few optimiser steps" alternative), Holistic against the pose-only solution, and the whole image
against MediaPipe alone.

Real footage (../shared/real, cam01, when it is there): the whole backend (person detector every
10th frame, subject tracked, landmarks on its region, fits, message) per image at 540 x 960 and
1080 x 1920, in CPU time of this process (all of MediaPipe's threads), beside the rendered-image
figure, with the share of the landmark model, the person detector and the fits.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import numpy as np
import torch

from muc_ros.eval.timing import BenchRow, time_ms

GROUP = "landmarks"
ADAM_STEPS = 100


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


def _real_rows(path: Path, frames: int, baseline_ms: float) -> List[BenchRow]:
    """CPU time per image of the whole landmarks backend on real frames, and where it goes."""
    import cv2

    from muc_ros.encoder.landmarks.backend import LandmarkEncoder
    from muc_ros.geometry.types import ImageFrame

    capture = cv2.VideoCapture(str(path))
    full = []
    for _ in range(frames):
        ok, bgr = capture.read()
        if not ok:
            break
        full.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    capture.release()
    rows = []
    for width, height in ((544, 960), (1088, 1920)):
        images = [f if f.shape[1] == width else cv2.resize(f, (width, height), interpolation=cv2.INTER_AREA)
                  for f in full]
        encoder = LandmarkEncoder()
        spent = {"landmarks": 0.0, "people": 0.0}
        for part, owner, method in (("landmarks", encoder.detector, "detect"), ("people", encoder.people, "detect")):
            def timed(*args, _call=getattr(owner, method), _part=part):
                t0 = time.process_time()
                try:
                    return _call(*args)
                finally:
                    spent[_part] += time.process_time() - t0
            setattr(owner, method, timed)
        warm = 5
        found = 0
        for i, image in enumerate(images):
            if i == warm:
                start, spent["landmarks"], spent["people"] = time.process_time(), 0.0, 0.0
            found += encoder.estimate([ImageFrame(i * 16_666_667, "cam0", "f", image)])[0] is not None
        n = len(images) - warm
        total = 1e3 * (time.process_time() - start) / n
        note = (f"real footage ../shared/real cam01, {n} frames at 60 fps after {warm} warm-up, {width}x{height}, "
                f"video mode, subject tracked, CPU time of the process (all threads), machine shared; "
                f"person found in {found} of {len(images)}")
        size = f"{height}x{width}"
        landmarks_ms, people_ms = 1e3 * spent["landmarks"] / n, 1e3 * spent["people"] / n
        rows += [
            BenchRow(GROUP, f"real {size}: total per image, CPU", total, "ms", baseline_ms,
                     "rendered 480x640 total", target="<= 33 ms" if width == 544 else "", note=note),
            BenchRow(GROUP, f"real {size}: landmark model (Holistic on the subject's region)", landmarks_ms, "ms",
                     total, "total", note=note),
            BenchRow(GROUP, f"real {size}: person detector (every 10th frame)", people_ms, "ms", total, "total",
                     note=note),
            BenchRow(GROUP, f"real {size}: fits, tokens, message", total - landmarks_ms - people_ms, "ms", total,
                     "total", note=note),
        ]
        encoder.close()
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
    finally:
        torch.set_num_threads(threads)
        video = real_video()
        real = _real_rows(video, 15 if quick else 60, t_total) if video is not None else []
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
