"""A comparison replay of a real robot opens anywhere: its size and first frame in Chromium.

Three runs of ANYmal C (example-robot-data: 12 joints, 19 textured COLLADA meshes shown on 45
links, JPEG textures), 10 s logged at 1 kHz, replayed at 30 fps, as ``mmctrl compare
--replay`` writes it (``benchmarks/replay_size.py`` builds it). Before meshes were stored once
and simplified, and the motion went by joint, quantised, this page was 81 MB and took
Chromium 109 s.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import pytest

pytest.importorskip("meshcat")
pytest.importorskip("example_robot_data")

from mmctrl.viz._meshes import DRAWN_BUDGET, TRIANGLE_BUDGET  # noqa: E402

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
#: the size target (issue 27) [B]
MAX_BYTES = 8_000_000
#: [ms from navigation] a hang guard, not the target: the first frame's target (10 s on a quiet
#: machine) is a speed target and lives in the benchmark (CONTRIBUTING.md); on 2 cores shared
#: at load 9 this page drew its first frame in 9-19 s
MAX_FIRST_FRAME_MS = 60_000


@pytest.fixture(scope="module")
def bench():
    sys.path.insert(0, str(BENCH))
    import replay_size

    return replay_size


@pytest.mark.slow  # about 10 s to read ANYmal's meshes and 10-40 s of Chromium (2 shared cores)
def test_three_anymal_runs_fit_8_mb_and_draw_their_first_frame(bench, tmp_path: Path) -> None:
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
    # SwiftShader: found, and the viewer draws without multisampling
    assert browser["software"] and not browser["antialias"]
    assert browser["first_frame_ms"] < MAX_FIRST_FRAME_MS
    page = (tmp_path / "anymal_c.html").read_text(encoding="utf-8")
    # each mesh file once: 19 files, however many links and robots show them, each within
    # the triangle budget
    assert page.count('"file":"') == 19
    scene = json.loads(re.search(r'id="mmctrl-config">(.*?)</script>', page, re.S).group(1))
    counts = [m["index"]["count"] // 3 for m in scene["scene"]["meshes"]]
    assert len(counts) == 19 and max(counts) <= TRIANGLE_BUDGET
    # what a frame draws: every link of every robot (111,000 triangles before the budget)
    drawn = sum(counts[i["mesh"]] for i in scene["scene"]["instances"])
    assert drawn <= DRAWN_BUDGET


@pytest.mark.parametrize("corners", [False, True])
def test_a_mesh_over_the_budget_is_simplified_within_it_and_keeps_its_shape(corners) -> None:
    """Quadric simplification (``fast-simplification``) of a sphere: within the budget,
    on the sphere, each texture coordinate near the one of its position; ``corners``: the
    vertices repeated per triangle corner, as an STL reader gives them (welded first)."""
    import numpy as np
    import trimesh

    from mmctrl.viz._meshes import decimated

    sphere = trimesh.creation.icosphere(subdivisions=5)  # 20480 triangles, radius 1
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    if corners:
        v, f = v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)
    uv = (v[:, :2] + 1.0) / 2.0
    out_v, out_f, out_uv = decimated(v, f, uv, 500)
    assert 400 < len(out_f) <= 500 and out_uv is not None and len(out_uv) == len(out_v)
    assert out_f.max() < len(out_v) and len(np.unique(np.sort(out_f, axis=1), axis=0)) == len(out_f)
    assert len(out_v) < 300  # welded: about half as many vertices as triangles
    radius = np.linalg.norm(out_v, axis=1)
    assert np.all(np.abs(radius - 1.0) < 0.02)
    assert np.all((out_uv >= 0) & (out_uv <= 1))
    assert np.abs(out_uv - (out_v[:, :2] + 1.0) / 2.0).max() < 0.05
    assert decimated(v, f, None, 500)[2] is None
    # within the budget: as it was
    same = decimated(v, f, uv, 30000)
    assert same[0] is v and same[1] is f and same[2] is uv


def test_the_triangles_a_frame_draws_are_within_the_drawn_budget(tmp_path: Path) -> None:
    """Two meshes, one shown on 30 links: each file within its budget, and every link's
    triangles together within :data:`DRAWN_BUDGET` (the files simplified alike: the one
    shown once keeps as large a share of its triangles as the other); a replay drawing
    less than the budget keeps every file as the per-file budget leaves it."""
    import trimesh

    from mmctrl.viz._meshes import MeshStore

    big, small = tmp_path / "big.stl", tmp_path / "small.stl"
    trimesh.creation.icosphere(subdivisions=5).export(big)  # 20480 triangles
    trimesh.creation.icosphere(subdivisions=4).export(small)  # 5120
    store = MeshStore()
    ids = [store.mesh(big)] + [store.mesh(small) for _ in range(30)]
    assert ids == [0] + [1] * 30
    counts = [m["index"]["count"] // 3 for m in store.payload()["meshes"]]
    assert max(counts) <= TRIANGLE_BUDGET
    drawn = counts[0] + 30 * counts[1]
    assert 0.9 * DRAWN_BUDGET < drawn <= DRAWN_BUDGET
    assert abs(counts[0] / counts[1] - 1.0) < 0.1  # both capped at 3000, then scaled alike
    alone = MeshStore()
    alone.mesh(big)
    alone.mesh(small)
    assert [m["index"]["count"] // 3 for m in alone.payload()["meshes"]] == [3000, 3000]


def test_the_benchmark_and_the_browser_tests_run_one_chromium(bench) -> None:
    """One list of Chromium flags for benchmarks/replay_size.py and the browser tests."""
    import conftest_viz

    from mmctrl.viz import chromium

    assert bench.CHROMIUM_FLAGS is conftest_viz.CHROMIUM_FLAGS is chromium.CHROMIUM_FLAGS
    assert bench.OFFLINE_FLAGS is conftest_viz.OFFLINE_FLAGS is chromium.OFFLINE_FLAGS
