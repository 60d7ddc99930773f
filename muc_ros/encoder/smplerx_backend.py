"""The "smplerx" encoder backend: camera images -> ViewEstimates with a SMPLer-X checkpoint.

One instance holds one network; several cameras share it through batched `estimate` calls.
It refuses to start without a real checkpoint (EncoderUnavailable): it never runs on random weights.
"""

from __future__ import annotations

import contextlib
import logging
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch

from muc_ros import __version__
from muc_ros.encoder.base import EncoderBackend, EncoderUnavailable
from muc_ros.encoder.boxes import PersonBoxSource, make_box_source
from muc_ros.encoder.smplerx import config as C
from muc_ros.encoder.smplerx.checkpoint import CheckpointError, load_checkpoint
from muc_ros.encoder.smplerx.model import SmplerXOutput
from muc_ros.encoder.smplerx.postprocess import SourceCamera, source_translation
from muc_ros.encoder.smplerx.preprocess import Crop, check_image, crop_for_box, crop_image
from muc_ros.encoder.smplerx.smplx_layer import HAND_JOINTS, load_smplerx_layer, run_smplx_layer
from muc_ros.geometry.types import ImageFrame, InvalidInput, SmplxParams, ViewEstimate

log = logging.getLogger(__name__)

CHECKPOINT_HELP = (
    "the SMPLer-X backend needs an official checkpoint: pass checkpoint=/path/to/smpler_x_{s32,b32,l32,h32}.pth.tar "
    "(ROS parameter 'checkpoint'; download from the SMPLer-X model zoo, github.com/caizhongang/SMPLer-X, "
    "'Pretrained Models'); it never runs on random weights"
)


def select_device(device: str, fp16: bool) -> torch.device:
    """torch.device for `device` ('cpu', 'cuda', 'cuda:N'); EncoderUnavailable when it is not usable here."""
    try:
        dev = torch.device(device)
    except RuntimeError:
        raise EncoderUnavailable(f"unknown device '{device}' (use cpu, cuda or cuda:N)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise EncoderUnavailable(f"device '{device}' asked for, but torch {torch.__version__} sees no CUDA GPU; use device=cpu")
    if fp16 and dev.type != "cuda":
        raise EncoderUnavailable("fp16 runs on CUDA only; use fp16=false on the CPU")
    return dev


class SmplerXEncoder(EncoderBackend):
    """SMPLer-X behind the EncoderBackend interface.

    checkpoint: path of smpler_x_<size>.pth.tar (required). size: expected size, None = the file's.
    device: 'cpu' | 'cuda' | 'cuda:N'. fp16: half-precision autocast on CUDA.
    body_model_path: SMPL-X .npz file or folder for SMPLer-X's SMPL-X layer (mean hand pose,
    pelvis); None = the embedded default body model.
    boxes: the person box source: 'full_frame', 'topic' (push boxes with
    self.boxes.update(camera_id, stamp_ns, box_xyxy)) or any PersonBoxSource (e.g. DetectorBoxes).
    focal_px: focal length of the source cameras in pixels, for params.transl; None = image diagonal.
    max_batch: crops per forward pass. strict: see load_checkpoint.
    """

    name = "smplerx"

    def __init__(
        self,
        checkpoint: Optional[str] = None,
        size: Optional[str] = None,
        device: str = "cpu",
        fp16: bool = False,
        body_model_path: Optional[str] = None,
        boxes: "str | PersonBoxSource" = "full_frame",
        focal_px: Optional[float] = None,
        max_batch: int = 8,
        strict: bool = True,
    ):
        if not checkpoint:
            raise EncoderUnavailable(CHECKPOINT_HELP)
        self.device = select_device(device, fp16)
        self.fp16 = bool(fp16)
        if max_batch < 1:
            raise ValueError(f"max_batch: got {max_batch}, expected >= 1")
        self.max_batch = int(max_batch)
        self.focal_px = focal_px
        self.boxes = make_box_source(boxes)
        try:
            self.model, self.report = load_checkpoint(
                checkpoint, size=size, strict=strict, device=self.device
            )
        except FileNotFoundError as exc:
            raise EncoderUnavailable(f"{exc}; {CHECKPOINT_HELP}") from None
        except CheckpointError as exc:
            raise EncoderUnavailable(str(exc)) from None
        log.info("%s", self.report.summary())
        self.size = C.get_size(self.report.size)
        self.name = f"smplerx_{self.size.name}"
        self.version = f"{__version__}+{self.report.fingerprint}"
        self.layer = load_smplerx_layer(body_model_path, device=self.device)

    @property
    def token_shapes(self) -> Dict[str, tuple]:
        return {
            "task_tokens": (C.NUM_TASK_TOKENS, self.size.embed_dim),
            "hand_tokens": (2 * C.NUM_HAND_POS_JOINTS, C.JOINT_FEAT_DIM),
        }

    def estimate(self, frames: Sequence[ImageFrame]) -> List[Optional[ViewEstimate]]:
        """One ViewEstimate per frame (None where the box source finds no person), same order.

        Frames of any size share one batched forward pass (max_batch crops at a time). A malformed
        image raises InvalidInput naming its camera.
        """
        crops: List[Optional[Crop]] = []
        for frame in frames:
            pixels = check_image(frame.pixels, f"camera '{frame.camera_id}'")
            box = self.boxes.box_for(frame)
            crops.append(None if box is None else crop_for_box(box, pixels.shape[1], pixels.shape[0]))
        todo = [i for i, c in enumerate(crops) if c is not None]
        results: List[Optional[ViewEstimate]] = [None] * len(frames)
        for start in range(0, len(todo), self.max_batch):
            chunk = todo[start : start + self.max_batch]
            net = self.infer(np.stack([crop_image(frames[i].pixels, crops[i]) for i in chunk]))
            with torch.inference_mode():
                smplx = run_smplx_layer(net, self.layer)
            out = net.to_numpy()
            out["hand_poses"] = smplx.full_pose[:, HAND_JOINTS].reshape(len(chunk), 2, 45).float().cpu().numpy()
            pelvis = smplx.pelvis.float().cpu().numpy()
            for row, i in enumerate(chunk):
                try:
                    results[i] = self._view_estimate(frames[i], crops[i], out, row, pelvis[row]).validated()
                except InvalidInput as exc:  # e.g. a non-finite output: drop the view, never publish it
                    log.warning("dropping SMPLer-X estimate: %s", exc)
        return results

    def infer(self, crops: np.ndarray) -> SmplerXOutput:
        """(B, 3, 512, 384) float32 RGB in [0, 1] -> network outputs (float32, on the model's device)."""
        x = torch.from_numpy(crops).to(self.device)
        autocast = torch.autocast("cuda", dtype=torch.float16) if self.fp16 else contextlib.nullcontext()
        with torch.inference_mode(), autocast:
            return self.model(x)

    def _view_estimate(self, frame: ImageFrame, crop: Crop, out: dict, row: int, pelvis: np.ndarray) -> ViewEstimate:
        h, w = frame.pixels.shape[:2]
        camera = SourceCamera.assumed(w, h, self.focal_px)
        params = SmplxParams(
            global_orient=out["root_pose"][row],
            body_pose=out["body_pose"][row],
            left_hand_pose=out["hand_poses"][row, 0],  # mean hand added: relative to the flat hand
            right_hand_pose=out["hand_poses"][row, 1],
            jaw_pose=out["jaw_pose"][row],
            betas=out["betas"][row],
            expression=out["expression"][row],
            transl=source_translation(out["cam_trans"][row], pelvis, crop, camera),
        )
        return ViewEstimate(
            stamp_ns=frame.stamp_ns,
            camera_id=frame.camera_id,
            frame_id=frame.frame_id,
            params=params,
            camera_estimate=out["cam_trans"][row],
            task_tokens=out["task_tokens"][row],
            hand_tokens=out["hand_tokens"][row],
            body_box=crop.xyxy,
            left_hand_box=crop.boxes_to_image(out["lhand_box"][row]),
            right_hand_box=crop.boxes_to_image(out["rhand_box"][row]),
            face_box=crop.boxes_to_image(out["face_box"][row]),
            image_width=w,
            image_height=h,
            encoder_name=self.name,
            encoder_version=self.version,
        )

    def close(self) -> None:
        self.model = None
        if self.device.type == "cuda":
            torch.cuda.empty_cache()
