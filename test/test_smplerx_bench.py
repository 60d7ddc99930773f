"""The SMPLer-X benchmark rows (slow: it times real forward passes)."""

import pytest

from muc_ros.bench.encoders import run


@pytest.mark.slow
def test_quick_bench_rows():
    rows = run(quick=True)
    assert [r.case for r in rows] == ["smplerx s32 batch 1", "smplerx s32 batch 4", "smplerx b32 batch 1", "smplerx b32 batch 4"]
    assert all(r.value > 0 and r.unit == "ms/img" and "img/s" in r.note for r in rows)
    assert rows[1].baseline == rows[0].value and "V100" in rows[0].target
