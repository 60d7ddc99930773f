"""`muc-ros body check | export | figure`."""

from __future__ import annotations

import numpy as np

from muc_ros.cli.main import main


def test_check_embedded_and_a_missing_file(capsys, tmp_path):
    assert main(["body", "check"]) == 0
    out = capsys.readouterr().out
    assert "embedded procedural model" in out and "10475 vertices" in out and "127 output joints" in out
    missing = tmp_path / "SMPLX_NEUTRAL.npz"
    assert main(["body", "check", "--model", str(missing)]) == 1
    err = capsys.readouterr().err
    assert str(missing) in err and "SMPLX_FEMALE.npz" in err


def test_export_then_check_the_file(capsys, tmp_path):
    path = tmp_path / "SMPLX_NEUTRAL.npz"
    assert main(["body", "export", "--out", str(path)]) == 0
    assert main(["body", "check", "--model", str(tmp_path)]) == 0
    assert f"SMPL-X file: {path}" in capsys.readouterr().out


def test_figure_writes_both_pngs(tmp_path):
    import cv2

    out, uv = tmp_path / "body.png", tmp_path / "uv.png"
    assert main(["body", "figure", "--out", str(out), "--uv-out", str(uv)]) == 0
    img, uvimg = cv2.imread(str(out)), cv2.imread(str(uv))
    assert img.shape == (720, 4 * 540, 3) and uvimg.shape == (256, 512, 3)
    # the body covers a fair part of each panel and is not background-coloured
    for k in range(4):
        panel = img[:, 540 * k:540 * (k + 1)]
        assert 0.04 < (np.abs(panel.astype(int) - 245).sum(2) > 30).mean() < 0.6
