"""FusionPipeline: a synchronised set of ViewEstimates in, one FusedBody (+ mesh) out.

    pipe = FusionPipeline.create(checkpoint=None, body_model_path=None, mode="jrn+srn", mixing="axis_angle")
    out = pipe.fuse(views, reference_camera_id="cam0", stamp_ns=t)
    outs = pipe.fuse_many([(views, "cam0", t), ...])   # offline: many sets in one batch, same results

fuse() is fuse_many() of one set. A batch pads every set to its largest view count; the padding is
masked (weight 0), so each set's result is what it would be alone.

Modes: the networks "jrn" (JRN pose, mean betas / expression) and "jrn+srn" (JRN pose, SRN betas /
expression), or a baseline without learning (baselines.py): "average" (plain mean of the views'
pose, betas and expression), "median" (per-joint chordal L1 median, robust to a gross view),
"chordal_mean", "confidence", "confidence_median". Mixing of rotations ("average" and the
networks): "axis_angle" (the paper's) or "so3" (chordal L2 mean).

srn_period_ns (jrn+srn): the SRN (the UV maps of every view and the U-Net, ~85 % of the fusion time)
runs on a set at most once per period, by set stamps; the sets in between mix their own views'
betas and expression with the logits the SRN gave the same cameras at the last set it ran on (the
softmax over views is taken again, over the views present). A set with a camera the last SRN set
did not have, or a stamp before it, runs the SRN itself. Which sets run it depends only on the
order and stamps of the sets, so the live node (one set at a time) and replay (batches, workers)
fuse alike. 0 = every set (fuse() is then a pure function of its views).

Root orientation, translation and eye poses are not fused (the cameras are uncalibrated): they
are the reference view's. If the reference camera is not among the valid views, the first valid
view in camera-id order serves as reference and FusedBody.reference_camera_id / frame_id say so.
Views with NaN / Inf or wrong sizes are dropped and listed in FusionOutput.masked; no valid view
raises InvalidInput (reason "no_valid_view"). With three or more views, a checkpoint with consensus
cues (the shipped ones) also compares the views with each other (consensus.py): a view whose
every body joint disagrees with the others is left out and listed in masked as "outlier" (the
reference moves to the first remaining view, as for a missing one), and a view whose mirror image
agrees better with the others is mirrored back before weighting and listed in FusionOutput.flipped.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from muc_ros.body.body_io import run_body
from muc_ros.fusion.baselines import BASELINES, BatchFusion, baseline_fusion, uniform_weights
from muc_ros.fusion.data import fused_confidence_of, fused_pose_of
from muc_ros.fusion.mixing import MIXING_MODES, mix_vectors
from muc_ros.fusion.model import MucFusion, default_checkpoint, load_model
from muc_ros.fusion.surface import BODY_CHUNK, SurfaceMaps
from muc_ros.geometry.types import FusedBody, InvalidInput, SmplxParams, ViewEstimate

NETWORK_MODES = ("jrn", "jrn+srn")
# The node's fusion_mode choices (geometry.types.FUSION_MODES) and the evaluation baselines.
PIPELINE_MODES = BASELINES + NETWORK_MODES
#: SRN logits kept for later sets (by set): the live node needs the last one, 2 replay workers a few
_SRN_CACHE_SETS = 8


class NoValidView(InvalidInput):
    """A set none of whose views can be fused; masked: camera_id -> why each view was dropped."""

    def __init__(self, message: str, masked: Dict[str, str]):
        super().__init__(message, "no_valid_view")
        self.masked = dict(masked)


@dataclass
class FusionOutput:
    """body: FusedBody; vertices (V, 3) float32 m and joints (J, 3) float32 m of the fused body (None
    when fuse_prepared was told not to pose it); faces (F, 3) int64; masked: camera_id -> reason for
    each dropped view ("outlier": its every body joint disagreed with the other views); flipped:
    camera ids of the views whose left and right were swapped back."""

    body: FusedBody
    vertices: Optional[np.ndarray]
    joints: Optional[np.ndarray]
    faces: np.ndarray
    masked: Dict[str, str] = field(default_factory=dict)
    flipped: List[str] = field(default_factory=list)


@dataclass
class SrnReuse:
    """Which rows of a batch run the SRN, and where every view takes its SRN logits from.

    rows (R,) long: the rows the SRN runs on. index (B, V) long: per view, a row of the logits table
    [the run rows' views, flattened (R*V); then `earlier`]. earlier: logits of views fused before,
    betas (E, NB) and expression (E, NE). Padded views may point anywhere (their weight is 0)."""

    rows: torch.Tensor
    index: torch.Tensor
    earlier: Tuple[torch.Tensor, torch.Tensor]


@dataclass(eq=False)
class PreparedSet:
    """A checked synchronised set (FusionPipeline.prepare): its valid views (input order), the
    reference view, the stamp (ns), the masked views (camera_id -> reason), the checks' time (ms),
    a serial number (order of prepare), and the set whose SRN logits it mixes with (None: its own)."""

    views: List[ViewEstimate]
    reference: ViewEstimate
    stamp_ns: int
    masked: Dict[str, str]
    check_ms: float
    serial: int = 0
    srn_source: Optional["PreparedSet"] = None

    @property
    def camera_ids(self) -> List[str]:
        return [v.camera_id for v in self.views]


def check_modes(mode: str, mixing: str) -> None:
    """ValueError unless mode is one of PIPELINE_MODES and mixing one of MIXING_MODES."""
    if mode not in PIPELINE_MODES:
        raise ValueError(f"unknown fusion mode '{mode}' (allowed: {', '.join(PIPELINE_MODES)})")
    if mixing not in MIXING_MODES:
        raise ValueError(f"unknown mixing '{mixing}' (allowed: {', '.join(MIXING_MODES)})")


def fuse_batch(model: Optional[MucFusion], maps: Optional[SurfaceMaps], data: Dict[str, torch.Tensor], mode: str,
               mixing: str, srn_reuse: Optional[SrnReuse] = None) -> BatchFusion:
    """Fuse stacked views (data keys as in fusion.data: task_tokens, hand_tokens, camera, mask, pose,
    betas, expression). The one code path the live pipeline, training checks and evaluation share.
    srn_reuse (jrn+srn): run the SRN on some rows only and mix every row with the logits it names."""
    check_modes(mode, mixing)
    if mode in BASELINES:
        return baseline_fusion(mode, data, mixing)
    mask = data["mask"]
    jrn = model.jrn(data["task_tokens"], data["hand_tokens"], data["camera"], data["pose"], mask, mixing)
    jw, pose = jrn.weights, jrn.pose
    flipped = outlier = None
    if model.jrn.consensus:
        flipped, outlier, mask = jrn.flipped, jrn.outlier, jrn.mask
    srn_logits = None
    if mode == "jrn+srn" and srn_reuse is None:
        srn = model.srn(maps.views(pose, data["betas"], data["expression"], mask), data["task_tokens"], data["camera"],
                        data["betas"], data["expression"], mask)
    elif mode == "jrn+srn":
        rows, run = srn_reuse.rows, {k: data[k][srn_reuse.rows] for k in ("betas", "expression", "task_tokens", "camera")}
        if len(rows):
            srn_logits = model.srn.logits(maps.views(pose[rows], run["betas"], run["expression"], mask[rows]),
                                          run["task_tokens"], run["camera"], mask[rows])
        else:  # every set reuses logits of sets fused before
            srn_logits = (run["betas"], run["expression"])
        table = [torch.cat([lg.flatten(0, 1), earlier]) for lg, earlier in zip(srn_logits, srn_reuse.earlier)]
        srn = model.srn.mix(table[0][srn_reuse.index], table[1][srn_reuse.index], data["betas"], data["expression"],
                            mask)
    if mode == "jrn+srn":
        bw, ew, betas, expression = srn.betas_weights, srn.expression_weights, srn.betas, srn.expression
    else:
        bw, ew = uniform_weights(mask, data["betas"].shape[-1]), uniform_weights(mask, data["expression"].shape[-1])
        betas, expression = mix_vectors(data["betas"], bw), mix_vectors(data["expression"], ew)
    return BatchFusion(pose, betas, expression, jw, bw, ew, srn_logits, flipped, outlier)


class FusionPipeline:
    """The fusion used by the fusion node and by offline replay (see the module docstring)."""

    def __init__(self, model: Optional[MucFusion], body_model, mode: str = "jrn+srn", mixing: str = "axis_angle",
                 checkpoint_path: str = "", srn_period_ns: int = 0, srn_tolerance_ns: int = 0):
        check_modes(mode, mixing)  # at construction, not at the first set
        if srn_period_ns < 0 or srn_tolerance_ns < 0:
            raise ValueError(f"srn_period_ns, srn_tolerance_ns: got {srn_period_ns}, {srn_tolerance_ns}, expected >= 0")
        self.model = model
        self.body_model = body_model
        self.mode = mode
        self.mixing = mixing
        self.checkpoint_path = checkpoint_path
        #: the SRN runs at most once per this period of set stamps (0 = every set), see the module docstring;
        #: a set counts as a period later when its stamp is within srn_tolerance_ns (stamp jitter) of it
        self.srn_period_ns, self.srn_tolerance_ns = int(srn_period_ns), int(srn_tolerance_ns)
        self.num_betas = model.config.num_betas if model is not None else body_model.num_betas
        self.num_expression = model.config.num_expression if model is not None else body_model.num_expression
        self.maps = SurfaceMaps(body_model, model.config.srn_map_size) if model is not None else None
        self._faces = body_model.faces.cpu().numpy().astype(np.int64)
        self._serials = itertools.count(1)
        self._srn_last: Optional[PreparedSet] = None  # the last prepared set that runs the SRN itself
        self._srn_cache: "OrderedDict[int, Dict[str, Tuple[torch.Tensor, torch.Tensor]]]" = OrderedDict()
        self._srn_cache_lock = threading.Lock()

    @property
    def precision(self) -> str:
        """'float32' or 'bfloat16': what the networks' products run in (see fusion.precision)."""
        return getattr(self.model.jrn, "precision", "float32") if self.model is not None else "float32"

    @classmethod
    def create(cls, checkpoint: Optional[str] = None, body_model_path: Optional[str] = None, mode: str = "jrn+srn",
               mixing: str = "axis_angle", device: str = "cpu", body_model=None,
               encoder_token_shapes: Optional[Dict[str, tuple]] = None, encoder_name: str = "the encoder",
               precision: str = "float32", srn_rate: float = 0.0, srn_tolerance_s: float = 0.0) -> "FusionPipeline":
        """Load the checkpoint (None: the one shipped for `encoder_name`, see fusion.model.default_checkpoint)
        and the body model (None: embedded default).

        encoder_token_shapes: the encoder's {'task_tokens': (T, D), 'hand_tokens': (H, Dh)}; a
        checkpoint trained on other sizes is refused (CheckpointError naming both). precision: the
        networks' ('float32', 'bfloat16' or 'auto', see fusion.precision). srn_rate: most SRN runs per
        second of set stamps (0 = every set), srn_tolerance_s the stamp jitter allowed for it.
        """
        if device != "cpu":
            raise ValueError(f"device: only 'cpu' is supported by the fusion pipeline, got {device!r}")
        if srn_rate < 0:
            raise ValueError(f"srn_rate: got {srn_rate}, expected >= 0 (Hz; 0 = every set)")
        if body_model is None:
            from muc_ros.body import load_body_model

            body_model = load_body_model(path=body_model_path)
        checkpoint = checkpoint or default_checkpoint(encoder_name)
        model = None
        if mode in NETWORK_MODES:
            model, _ = load_model(checkpoint, encoder_token_shapes, encoder_name)
            model.set_precision(precision)
        return cls(model, body_model, mode, mixing, checkpoint, srn_period_ns=int(1e9 / srn_rate) if srn_rate else 0,
                   srn_tolerance_ns=int(srn_tolerance_s * 1e9))

    @property
    def expected_token_shapes(self) -> Dict[str, tuple]:
        """{'task_tokens': (T, D), 'hand_tokens': (H, Dh)} the networks need ({} in "average" mode)."""
        return self.model.token_shapes if self.model is not None else {}

    def _check_view(self, view: ViewEstimate) -> ViewEstimate:
        v = view.validated()
        where = f"ViewEstimate from camera '{v.camera_id}': "
        if v.params.betas.size != self.num_betas or v.params.expression.size != self.num_expression:
            raise InvalidInput(f"{where}{v.params.betas.size} betas and {v.params.expression.size} expression "
                               f"coefficients, expected {self.num_betas} and {self.num_expression}", "wrong_length")
        for name, shape in self.expected_token_shapes.items():
            if tuple(getattr(v, name).shape) != tuple(shape):
                raise InvalidInput(f"{where}{name} shape {tuple(getattr(v, name).shape)}, expected {tuple(shape)} "
                                   f"(the fusion checkpoint's)", "token_shape")
        return v

    def prepare(self, views: Sequence[ViewEstimate], reference_camera_id: str, stamp_ns: int) -> PreparedSet:
        """Check one synchronised set: bad and duplicate views are masked (reasons kept), the
        reference view chosen. Raises InvalidInput (reason "no_valid_view") when no view is left."""
        t0 = time.perf_counter()
        masked: Dict[str, str] = {}
        valid: List[ViewEstimate] = []
        for view in views:
            try:
                checked = self._check_view(view)
            except InvalidInput as exc:
                masked[view.camera_id or "?"] = exc.reason
                continue
            if any(v.camera_id == checked.camera_id for v in valid):
                masked[checked.camera_id] = "duplicate_camera"
                continue
            valid.append(checked)
        if not valid:
            detail = ", ".join(f"{k}: {r}" for k, r in masked.items()) or "empty set"
            raise NoValidView(f"fusion at stamp {stamp_ns}: no valid view ({detail})", masked)
        ref = next((v for v in valid if v.camera_id == reference_camera_id), None) or min(valid, key=lambda v: v.camera_id)
        prepared = PreparedSet(valid, ref, int(stamp_ns), masked, (time.perf_counter() - t0) * 1e3, next(self._serials))
        prepared.srn_source = self._srn_source(prepared)
        return prepared

    def _srn_source(self, prepared: PreparedSet) -> Optional[PreparedSet]:
        """The earlier set whose SRN logits `prepared` reuses, or None when it runs the SRN itself."""
        if self.mode != "jrn+srn" or not self.srn_period_ns:
            return None
        last = self._srn_last
        if (last is not None and 0 <= prepared.stamp_ns - last.stamp_ns < self.srn_period_ns - self.srn_tolerance_ns
                and set(prepared.camera_ids) <= set(last.camera_ids)):
            return last
        self._srn_last = prepared
        return None

    def fuse(self, views: Sequence[ViewEstimate], reference_camera_id: str, stamp_ns: int) -> FusionOutput:
        """Fuse one synchronised set (any number of views >= 1)."""
        return self.fuse_many([(views, reference_camera_id, stamp_ns)])[0]

    def fuse_many(self, sets: Sequence[Tuple[Sequence[ViewEstimate], str, int]]) -> List[FusionOutput]:
        """Fuse several sets (views, reference_camera_id, stamp_ns) in one batch; outputs in the sets'
        order, each the same (to float rounding) as fuse() of that set alone. InvalidInput when a set
        has no valid view (use prepare + fuse_prepared to drop such sets one by one)."""
        return self.fuse_prepared([self.prepare(*s) for s in sets])

    def fuse_prepared(self, sets: Sequence[PreparedSet],
                      with_vertices: Optional[Sequence[bool]] = None) -> List[FusionOutput]:
        """Fuse prepared sets as one batch: views padded to the largest set (masked), one network pass,
        then the body layer BODY_CHUNK bodies at a time. FusedBody.latency_ms: the set's checks plus
        its share of the batch time. with_vertices: per set, whether to pose the fused body (None:
        all); FusionOutput.vertices and joints are None for the others (nothing shows the mesh)."""
        if not sets:
            return []
        posed = [b for b, wanted in enumerate(with_vertices or [True] * len(sets)) if wanted]
        t0 = time.perf_counter()
        with torch.no_grad():
            batch, reuse = self._srn_plan(sets)
            fused = fuse_batch(self.model, self.maps, self._stack(batch), self.mode, self.mixing, reuse)
            if reuse is not None:
                self._remember_srn(batch, reuse, fused.srn_logits)
            used = [self._used_views(s, fused, b) for b, s in enumerate(sets)]
            references = [self._reference(s, [s.views[k] for k in keep]) for s, keep in zip(sets, used)]
            params = [self._fused_params(ref, fused, b) for b, ref in enumerate(references)]
            bodies = [run_body(self.body_model, [params[b] for b in posed[i:i + BODY_CHUNK]])
                      for i in range(0, len(posed), BODY_CHUNK)]
        vertices: List[Optional[np.ndarray]] = [None] * len(sets)
        joints: List[Optional[np.ndarray]] = [None] * len(sets)
        if bodies:
            for b, v, j in zip(posed, torch.cat([o.vertices for o in bodies]).float().numpy(),
                               torch.cat([o.joints for o in bodies]).float().numpy()):
                vertices[b], joints[b] = v, j
        share_ms = (time.perf_counter() - t0) * 1e3 / len(sets)
        outputs = []
        for b, (s, keep, ref) in enumerate(zip(sets, used, references)):
            masked = dict(s.masked)
            masked.update({v.camera_id: "outlier" for k, v in enumerate(s.views) if k not in keep})
            flipped = [] if fused.flipped is None else [s.views[k].camera_id for k in keep if bool(fused.flipped[b, k])]
            body = FusedBody(
                stamp_ns=s.stamp_ns, frame_id=ref.frame_id, params=params[b],
                reference_camera_id=ref.camera_id, camera_ids=[s.views[k].camera_id for k in keep],
                view_stamps_ns=[s.views[k].stamp_ns for k in keep],
                joint_weights=fused.joint_weights[b, keep].numpy().astype(np.float32),
                betas_weights=fused.betas_weights[b, keep].numpy().astype(np.float32),
                expression_weights=fused.expression_weights[b, keep].numpy().astype(np.float32),
                fusion_mode=self.mode, latency_ms=s.check_ms + share_ms,
            )
            outputs.append(FusionOutput(body=body, vertices=vertices[b], joints=joints[b], faces=self._faces,
                                        masked=masked, flipped=flipped))
        return outputs

    def _srn_plan(self, sets: Sequence[PreparedSet]) -> Tuple[List[PreparedSet], Optional[SrnReuse]]:
        """The rows to fuse (the sets, then the earlier sets they reuse whose logits are no longer
        cached: fused again, not output) and the SrnReuse (None: no srn_rate, every set runs the SRN)."""
        if self.mode != "jrn+srn" or not self.srn_period_ns:
            return list(sets), None
        batch = list(sets)
        row_of = {s.serial: b for b, s in enumerate(batch)}
        earlier: Dict[int, Dict[str, Tuple[torch.Tensor, torch.Tensor]]] = {}  # source serial -> camera -> logits
        for s in sets:
            source = s.srn_source
            if source is None or source.serial in row_of or source.serial in earlier:
                continue
            cached = self._cached_srn(source.serial)
            if cached is None:
                row_of[source.serial] = len(batch)
                batch.append(source)
            else:
                earlier[source.serial] = cached
        runs = [b for b, s in enumerate(batch) if s.srn_source is None]
        num_views = max(len(s.views) for s in batch)
        where = {(batch[b].serial, cam): k * num_views + i for k, b in enumerate(runs)
                 for i, cam in enumerate(batch[b].camera_ids)}
        table: List[Tuple[torch.Tensor, torch.Tensor]] = []
        for serial, logits in earlier.items():
            for cam, pair in logits.items():
                where[(serial, cam)] = len(runs) * num_views + len(table)
                table.append(pair)
        index = torch.tensor([[where[((s.srn_source or s).serial, cam)] for cam in s.camera_ids]
                              + [0] * (num_views - len(s.views)) for s in batch])
        stacked = tuple(torch.stack([pair[k] for pair in table]) if table else torch.zeros(0, size)
                        for k, size in enumerate((self.num_betas, self.num_expression)))
        return batch, SrnReuse(torch.tensor(runs, dtype=torch.long), index, stacked)

    def _cached_srn(self, serial: int) -> Optional[Dict[str, Tuple[torch.Tensor, torch.Tensor]]]:
        with self._srn_cache_lock:
            return self._srn_cache.get(serial)

    def _remember_srn(self, batch: Sequence[PreparedSet], reuse: SrnReuse,
                      logits: Tuple[torch.Tensor, torch.Tensor]) -> None:
        """Keep the logits of the sets the SRN ran on, per camera, for the sets after them (a few sets)."""
        with self._srn_cache_lock:
            for k, r in enumerate(reuse.rows.tolist()):
                source = batch[r]
                self._srn_cache[source.serial] = {cam: (logits[0][k, i], logits[1][k, i])
                                                  for i, cam in enumerate(source.camera_ids)}
            while len(self._srn_cache) > _SRN_CACHE_SETS:
                self._srn_cache.popitem(last=False)

    @staticmethod
    def _used_views(s: PreparedSet, fused: BatchFusion, b: int) -> List[int]:
        """Indices (into s.views) of the views the fusion weighted: all but the JRN's outliers."""
        if fused.outlier is None:
            return list(range(len(s.views)))
        return [k for k in range(len(s.views)) if not bool(fused.outlier[b, k])]

    @staticmethod
    def _reference(s: PreparedSet, used: List[ViewEstimate]) -> ViewEstimate:
        """The prepared reference, unless it was an outlier: then the first used view in camera-id order."""
        if any(v is s.reference for v in used):
            return s.reference
        return min(used, key=lambda v: v.camera_id)

    @staticmethod
    def _fused_params(ref: ViewEstimate, fused: BatchFusion, b: int) -> SmplxParams:
        """Set b's fused body: fused pose, betas and expression; root, eyes and translation of its reference view."""
        pose = fused.pose[b].numpy()
        return SmplxParams(
            global_orient=ref.params.global_orient, body_pose=pose[:21].reshape(-1),
            left_hand_pose=pose[21:36].reshape(-1), right_hand_pose=pose[36:51].reshape(-1), jaw_pose=pose[51],
            leye_pose=ref.params.leye_pose, reye_pose=ref.params.reye_pose, betas=fused.betas[b].numpy(),
            expression=fused.expression[b].numpy(), transl=ref.params.transl,
        ).validated("fused body: ")

    def _stack(self, sets: Sequence[PreparedSet]) -> Dict[str, torch.Tensor]:
        """Batch tensors (fusion.data keys) of the sets' valid views, padded with zeros to the largest
        set; mask (B, V) marks the real views."""
        num = max(len(s.views) for s in sets)

        def t(values_of) -> torch.Tensor:
            rows = []
            for s in sets:
                values = np.stack([values_of(v) for v in s.views])
                rows.append(np.concatenate([values, np.zeros((num - len(values),) + values.shape[1:], values.dtype)]))
            return torch.as_tensor(np.stack(rows), dtype=torch.float32)

        data = {
            "mask": torch.as_tensor([[k < len(s.views) for k in range(num)] for s in sets]),
            "pose": t(lambda v: fused_pose_of(v.params)),
            "betas": t(lambda v: v.params.betas),
            "expression": t(lambda v: v.params.expression),
            "camera": t(lambda v: v.camera_estimate),
            "confidence": t(fused_confidence_of),
        }
        if self.model is not None:
            data["task_tokens"] = t(lambda v: v.task_tokens)
            data["hand_tokens"] = t(lambda v: v.hand_tokens)
        return data

