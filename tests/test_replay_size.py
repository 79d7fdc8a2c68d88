"""A comparison replay of a real robot opens anywhere: its size and first frame in Chromium.

Three runs of ANYmal C (example-robot-data: 12 joints, 19 textured COLLADA meshes shown on 45
links, JPEG textures), 10 s logged at 1 kHz, replayed at 30 fps, as ``mmctrl compare
--replay`` writes it (``benchmarks/replay_size.py`` builds it). Before meshes were stored once
and the motion went by joint, quantised, this page was 81 MB and took Chromium 109 s.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pytest

pytest.importorskip("meshcat")
pytest.importorskip("example_robot_data")

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
#: the targets (issue 27): the page's size [B] and its first frame [ms from navigation]
MAX_BYTES = 8_000_000
MAX_FIRST_FRAME_MS = 10_000


@pytest.fixture(scope="module")
def bench():
    sys.path.insert(0, str(BENCH))
    import replay_size

    return replay_size


@pytest.mark.slow  # about 10 s to read ANYmal's meshes and 10-40 s of Chromium (2 shared cores)
def test_three_anymal_runs_fit_8_mb_and_draw_within_10_s(bench, tmp_path: Path) -> None:
    from conftest_viz import chromium_or_skip

    chromium_or_skip()
    args = argparse.Namespace(
        duration=10.0, rate=1000.0, runs=3, fps=30.0, timeout=120.0, budget=100, no_browser=False
    )
    row = bench.measure("anymal_c", args, tmp_path)
    browser = row["browser"]
    print(f"\n{row['bytes'] / 1e6:.2f} MB, written in {row['write_s']:.1f} s; Chromium {browser}")
    assert row["joints"] == 12 and row["runs"] == 3
    assert row["bytes"] < MAX_BYTES
    assert browser["ready"] and browser["errors"] == 0
    assert browser["first_frame_ms"] < MAX_FIRST_FRAME_MS
    page = (tmp_path / "anymal_c.html").read_text(encoding="utf-8")
    # each mesh file once: 19 files, however many links and robots show them
    assert page.count('"file":"') == 19
