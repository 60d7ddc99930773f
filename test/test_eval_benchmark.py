"""The evaluation runs end to end on a small synthetic set and writes JSON, Markdown and PNG."""

import json

import pytest
import torch

from muc_ros.body import load_body_model
from muc_ros.eval.benchmark import check_targets, evaluate, oracle_fusion, synthetic_test_set
from muc_ros.eval.report import write_report
from muc_ros.fusion.baselines import BASELINES
from muc_ros.fusion.model import ModelConfig, MucFusion


@pytest.fixture(scope="module")
def body():
    return load_body_model()


def test_evaluate_and_report(tmp_path, body):
    data = synthetic_test_set(body, 8, 3, seed=8, cache=str(tmp_path))
    assert len(list(tmp_path.glob("test_sim-noise-2_seed8_n8_v3.pt"))) == 1  # another simulator's cache: another name
    assert torch.equal(synthetic_test_set(body, 8, 3, seed=8, cache=str(tmp_path))["pose"], data["pose"])
    torch.manual_seed(0)
    results = evaluate(MucFusion(ModelConfig()).eval(), body, data, max_cameras=3, progress=False)
    assert sorted(results) == ["1", "2", "3"]
    for method in ("single", "best_single", *BASELINES, "jrn", "jrn+srn", "jrn+srn:so3", "oracle"):
        assert results["3"][method]["pa_mpjpe"] > 0 and results["3"][method]["body_geodesic_deg"] > 0
    # with one camera every method is that camera
    one = results["1"]
    assert one["average"] == one["median"] == one["confidence"] == one["jrn+srn"] == one["oracle"] == one["single"]
    assert results["3"]["best_single"]["pa_mpjpe"] <= results["3"]["single"]["pa_mpjpe"]
    targets = check_targets(results, 3)
    assert {"gain_pa_mpjpe_vs_strongest_baseline", "gain_body_geodesic_vs_strongest_baseline", "gap_to_oracle_pa_mpjpe_mm",
            "falls_every_step"} <= set(targets)
    best = targets["strongest_baseline_pa_mpjpe"]
    assert best in BASELINES and all(results["3"][best]["pa_mpjpe"] <= results["3"][m]["pa_mpjpe"] for m in BASELINES)
    leakage = {"r2": 0.2, "oracle_r2": 0.5, "ceiling": 0.45}
    paths = write_report(results, targets, {"note": "test"}, str(tmp_path / "out"), leakage)
    assert json.loads(open(paths["json"]).read())["results"]["2"]["jrn"]["mpjpe"] > 0
    markdown = open(paths["markdown"]).read()
    assert "| jrn+srn |" in markdown and "| median |" in markdown and "R^2" in markdown and "body geodesic" in markdown
    assert open(paths["plot"], "rb").read(8) == b"\x89PNG\r\n\x1a\n"


def test_oracle_weights_follow_the_true_inverse_variance():
    data = {"mask": torch.ones(1, 2, dtype=torch.bool), "pose": torch.zeros(1, 2, 52, 3),
            "betas": torch.tensor([[[0.0] * 10, [1.0] * 10]]), "expression": torch.zeros(1, 2, 10),
            "sigma_pose": torch.ones(1, 2, 52), "sigma_betas": torch.tensor([[[1.0] * 10, [2.0] * 10]]),
            "sigma_expression": torch.ones(1, 2, 10)}
    fused = oracle_fusion(data)
    assert torch.allclose(fused.betas, torch.full((1, 10), 0.2))  # weights 1 : 1/4
