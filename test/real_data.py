"""Where the real 4-camera footage is (../shared/real/pose2sim_multiperson, README "Real data").

The project root's nearest ancestor holding shared/real is used, so a checkout in a worktree below
the project folder finds it too. Tests that need it skip with the path they looked for.
"""

from __future__ import annotations

import pathlib

_ROOT = pathlib.Path(__file__).resolve().parents[1]


def _find_real_dir() -> pathlib.Path:
    for folder in _ROOT.parents:
        candidate = folder / "shared" / "real" / "pose2sim_multiperson"
        if candidate.is_dir():
            return candidate
    return _ROOT.parent / "shared" / "real" / "pose2sim_multiperson"


REAL_DIR = _find_real_dir()
REAL_VIDEOS = sorted((REAL_DIR / "videos").glob("cam*.mp4"))
