"""What a command costs around its closed loops (issue 27): the modules it imports, its
exit, its logs' writing. The time itself is measured by ``benchmarks/commands.py`` (the
machines are shared: no test here reads a clock)."""

from __future__ import annotations

import functools
import json
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from mmctrl.signals.log import SimulationLog
from mmctrl.studies.experiment import run_scenario
from mmctrl.studies.scenario import load_scenario

#: libraries ``compare --no-figures`` needs none of (figures, MuJoCo, tuning, sweeps on a
#: cluster, replays, meshes, the QP controller); scipy's submodules that mmctrl imports
#: only for other scenarios (splines, support polygons, a sweep's statistics). numba
#: itself imports ``scipy.linalg`` (its BLAS check) when it loads the kernels.
HEAVY = (
    "matplotlib",
    "mujoco",
    "optuna",
    "dask",
    "distributed",
    "meshcat",
    "yourdfpy",
    "trimesh",
    "pink",
    "proxsuite",
    "PIL",
    "pandas",
    "pyarrow",
    "scipy.interpolate",
    "scipy.spatial",
    "scipy.stats",
    "scipy.optimize",
)

_CHILD = """
import atexit, gc, json, sys
atexit.register(lambda: print(json.dumps({"frozen": gc.get_freeze_count()})))
from mmctrl.cli import main
sys.argv = ["mmctrl", *json.loads(sys.argv[1])]
code = main()
print(json.dumps({"code": code, "modules": sorted(sys.modules), "during": gc.get_freeze_count()}))
"""


@functools.cache
def _compare_process() -> dict[str, Any]:
    """One ``mmctrl compare case-b --no-figures`` (every controller, 10 ms) as the console
    script runs it: its exit code, the modules it imported and what ``gc`` holds frozen
    when the interpreter exits."""
    out = tempfile.mkdtemp(prefix="mmctrl-overhead-")
    argv = ["compare", "case-b", "--no-figures", "--quiet", "--duration", "0.01", "--out", out]
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(argv)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    lines = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    result: dict[str, Any] = {}
    for line in lines:
        result.update(line)
    result["out"] = Path(out)
    return result


def test_compare_without_figures_imports_no_heavy_library() -> None:
    """Each of these costs a command 0.2-1 s of CPU to import; none draws, tunes, meshes
    or solves a QP in ``compare case-b --no-figures``."""
    result = _compare_process()
    assert result["code"] == 0 and (result["out"] / "report.md").is_file()
    modules = set(result["modules"])
    assert "mmctrl.sim.simulate" in modules and "pinocchio" in modules  # it did run
    imported = [m for m in HEAVY if m in modules]
    assert not imported, f"compare --no-figures imported {imported}"


def test_the_command_line_spares_the_garbage_collector_its_imports_and_exit() -> None:
    """The interpreter's collections at exit, over numba's, Pinocchio's and numpy's
    objects, cost a command about 0.3 s of CPU: the console script's ``main()`` freezes
    the collector at exit (a handler registered before ``main`` runs after its), and the
    modules imported before it starts."""
    result = _compare_process()
    assert result["during"] > 10_000  # the imports' objects: never collected again
    assert result["frozen"] > result["during"] + 10_000  # and at exit every other one


def test_main_with_arguments_leaves_the_collector_alone() -> None:
    """``main(argv)`` (a test, a notebook) does not touch the caller's process at exit."""
    code = (
        "import atexit, gc\n"
        "atexit.register(lambda: print(gc.get_freeze_count()))\n"
        "from mmctrl.cli import main\n"
        "try:\n    main(['--version'])\nexcept SystemExit:\n    pass\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "0"


@functools.cache
def _short_log() -> SimulationLog:
    scenario = load_scenario("case-b").with_value("duration", 0.05)
    return run_scenario(scenario, ["ctc"])["ctc"].log


def _same(a: SimulationLog, b: SimulationLog) -> None:
    for name in ("t", "coords", "eta", "tau", "ref_pose", "ref_velocity", "q_d", "dq_d"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.signals.keys() == b.signals.keys()
    for key in a.signals:
        assert np.array_equal(a.signals[key], b.signals[key]), key
    assert a.meta == b.meta


def test_a_log_is_stored_uncompressed_and_reads_back_the_same(tmp_path: Path) -> None:
    """Deflating a log's float series (which hardly compress) took most of what ``compare``
    spent writing: the members are stored; ``compress=True`` still deflates them."""
    log = _short_log()
    stored = log.save(tmp_path / "stored.npz")
    deflated = log.save(tmp_path / "deflated.npz", compress=True)
    with zipfile.ZipFile(stored) as archive:
        assert {i.compress_type for i in archive.infolist()} == {zipfile.ZIP_STORED}
    with zipfile.ZipFile(deflated) as archive:
        assert {i.compress_type for i in archive.infolist()} == {zipfile.ZIP_DEFLATED}
    _same(SimulationLog.load(stored), log)
    _same(SimulationLog.load(deflated), log)


def test_the_csv_is_what_the_csv_module_writes(tmp_path: Path) -> None:
    """The rows are joined without ``csv.writer``'s per-field calls (40% of the CSV's CPU):
    the same bytes, special floats included."""
    import copy
    import csv
    import io

    log = copy.deepcopy(_short_log())
    log.eta[2, 0], log.eta[4, 0], log.tau[6, 1] = np.nan, -np.inf, -0.0  # rows kept
    path = log.to_csv(tmp_path / "ctc.csv", every=2)
    cols = log.columns()
    expected = io.StringIO()
    expected.write(path.read_text().splitlines(keepends=True)[0])  # the thinning note
    writer = csv.writer(expected)
    writer.writerow(list(cols))
    writer.writerows(np.column_stack(list(cols.values()))[::2].tolist())
    assert path.read_bytes() == expected.getvalue().encode()
    assert "nan" in expected.getvalue() and "-inf" in expected.getvalue()
