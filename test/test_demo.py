"""`muc-ros demo` and `muc-ros check` end to end, on a short recording."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from muc_ros.bag.io import BagReader
from muc_ros.cli.main import main


def test_demo_writes_every_file_and_fusion_beats_a_single_view(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--cameras", "3", "--seconds", "1", "--fps", "8", "--seed", "5"]) == 0
    printed = capsys.readouterr().out
    for name in ("recording", "fused.mcap", "contact_sheet.png", "demo_metrics.md"):
        assert (out / name).exists(), f"demo did not write {name}"
        assert name in printed, f"demo's closing lines do not mention {name}"
    with BagReader(out / "fused.mcap") as reader:
        counts = {t.name: t.count for t in reader.topics}
    assert counts["/fused_body"] == 8 and counts["/mesh"] > 0 and counts["/markers"] > 0
    sheet = np.asarray(Image.open(out / "contact_sheet.png").convert("RGB"))
    assert sheet.shape[0] > 400 and sheet.std() > 10, "contact sheet is blank"
    table = (out / "demo_metrics.md").read_text()
    rows = {line.split("|")[1].strip(): [float(c) for c in line.split("|")[2:-1]]
            for line in table.splitlines() if line.startswith("| ") and line.split("|")[2].strip()[:1].isdigit()}
    single, fused = rows["single view (mean over cameras)"], rows["fused, 3 cameras"]
    assert fused[0] < single[0], f"fused PA-MPJPE {fused[0]} not below the mean single view's {single[0]}"
    for baseline in ("average", "chordal_mean", "median", "confidence", "confidence_median"):
        assert len(rows[f"{baseline}, 2 cameras"]) == len(rows[f"{baseline}, 3 cameras"]) == 6  # geodesic too
    assert "fused, 3 cameras: PA-MPJPE" in table and "strongest baseline" in table


@pytest.mark.graph
def test_check_lists_models_and_exits_zero():
    result = subprocess.run([sys.executable, "-m", "muc_ros.cli.main", "check"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "embedded procedural model" in result.stdout
    assert "fusion_default.pt (present)" in result.stdout
