"""The SMPLer-X manifests (smplerx_<size>.json) for the smplerx tests.

test/specs/ holds verbatim copies of shared/specs/ (the compatibility facts listed from the official
model classes, see test/specs/README.md), so a fresh clone tests without the shared workspace.
"""

from __future__ import annotations

import json
import pathlib

_HERE = pathlib.Path(__file__).resolve()
SPECS = _HERE.parent / "specs"


def manifest(size: str) -> dict:
    with open(SPECS / f"smplerx_{size}.json", encoding="utf-8") as f:
        return json.load(f)
