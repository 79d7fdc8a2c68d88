"""Commands benchmark: where a user's wait goes, for ``mmctrl run`` and ``mmctrl compare``.

Each command runs in a fresh process, as a user runs it (``--repeat`` times, interleaved
with its other variants so that the machine's load moves them alike), on the built-in
scenarios (Case A and Case B; ``--cases``), with and without ``--no-figures``. The child
process times, exclusively (an inner phase is not billed to the one that called it):

* ``startup``: the Python interpreter, until the benchmark's child code runs (the
  parent's wall time of the process minus the child's own);
* ``import``: ``import mmctrl.cli`` (Pinocchio, numpy, the command line) and numba;
* ``build``: the robot, reference and initial state (``assembly.build``) and each
  controller's parts (``assembly.assemble``: nominal model, controller, plant);
* ``kernels``: numba's dispatchers loading the compiled kernels from its cache (or
  compiling them, on a cold cache), numba's target context and its registries included;
* ``simulation``: the closed loops (``mmctrl.sim.simulate.simulate``) without the kernels'
  loading;
* ``studies``: the report's ``[[report.study]]`` runs (``compare --studies`` only);
* ``figures``: the PNG figures, the matplotlib import included: the command's wait for its
  figures' worker and their writing (``figures_cpu`` adds the worker's CPU seconds,
  ``worker_cpu``; a command that draws them itself: the drawing);
* ``writing``: the logs, CSVs, ``metrics.json`` and the report (``write_results`` and
  ``write_report`` without their figures);
* ``other``: the rest (argument parsing, checks, the output folder's lock and manifest).

Each phase's CPU seconds of the child process are reported too (``PHASE_cpu``; less
sensitive to other processes on the cores): ``cpu`` is the whole child process's CPU
(``getrusage`` of the parent's children: the interpreter's start and exit included),
``startup_cpu`` what of it no other phase took. The ratios use baselines measured in the
same parent process: ``figures_ratio``, a command's median wall time with figures over the
same command's with ``--no-figures`` (issue 27: ``run`` within 1.5); ``overhead_s`` and
``overhead_cpu``, the wall and CPU seconds beyond the closed loops (``cpu`` minus
``simulation_cpu``: the interpreter, imports, build, kernels' loading, writing; issue 27:
``compare --no-figures`` within 2 s, :data:`OVERHEAD_TARGET`, checked on the CPU seconds
since the machine's load moves the wall's); ``figures_ratio_cpu``, the same ratio in CPU.

The children write Python's bytecode cache (``__pycache__``) as any installed Python does,
even under ``PYTHONDONTWRITEBYTECODE`` (set in some sandboxes: with it every command would
compile mmctrl's modules from source again, about 0.3 s of CPU), and the parent compiles
``mmctrl/`` first so that the first round is not billed for it.

    python benchmarks/commands.py                      # table: both cases, run and compare
    python benchmarks/commands.py --json               # one JSON object
    python benchmarks/commands.py --cases case-b --commands run --repeat 5
    python benchmarks/commands.py --duration 0.5 --repeat 1   # quick
    python benchmarks/commands.py --studies            # compare with --studies as well
    python benchmarks/commands.py --root ../old        # another checkout's mmctrl (before/after)

Run ``mmctrl warmup`` first (otherwise the first process compiles the kernels).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.abc
import importlib.machinery
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
ROOT = Path(__file__).resolve().parents[1]

PHASES = (
    "startup",
    "import",
    "build",
    "kernels",
    "simulation",
    "studies",
    "figures",
    "writing",
    "other",
)
#: issue 27: ``compare CASE --no-figures`` within this many seconds beyond its closed loops
OVERHEAD_TARGET = 2.0
#: the controller ``run`` runs per case (the issue's example for Case B)
RUN_CONTROLLER = {"case-a": "hsmnn", "case-b": "ctc"}


# ------------------------------------------------------------------ the child process
class _Phases:
    """Exclusive wall time per phase: time spent in a nested phase is billed to it only."""

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(PHASES, 0.0)
        self.cpu = dict.fromkeys(PHASES, 0.0)  # this process's CPU seconds, the same way
        self._stack: list[list[Any]] = []  # [phase, inner wall, inner CPU]

    @contextlib.contextmanager
    def phase(self, name: str) -> Iterator[None]:
        start, start_cpu = time.perf_counter(), time.process_time()
        self._stack.append([name, 0.0, 0.0])
        try:
            yield
        finally:
            _, inner, inner_cpu = self._stack.pop()
            total = time.perf_counter() - start
            total_cpu = time.process_time() - start_cpu
            self.seconds[name] += total - inner
            self.cpu[name] += total_cpu - inner_cpu
            if self._stack:
                self._stack[-1][1] += total
                self._stack[-1][2] += total_cpu

    def wrap(self, owner: Any, attribute: str, name: str) -> None:
        """``owner.attribute`` (a function) timed as phase ``name``."""
        fn = getattr(owner, attribute)

        def timed(*args: Any, **kwargs: Any) -> Any:
            with self.phase(name):
                return fn(*args, **kwargs)

        setattr(owner, attribute, timed)


class _TimedImport(importlib.abc.MetaPathFinder):
    """Times the execution of one module's import (and what it imports) as a phase (``name``;
    ``None``: the phase that imports it), then lets ``then(module)`` wrap its functions:
    a module the command may never import is not imported for the timing's sake."""

    def __init__(self, phases: _Phases, module: str, name: str | None, then: Callable[[Any], None]):
        self.phases, self.module, self.name, self.then = phases, module, name, then

    def find_spec(self, fullname: str, path: Any, target: Any = None) -> Any:
        if fullname != self.module:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None:
            return None
        loader, phases, name, then = spec.loader, self.phases, self.name, self.then
        execute = loader.exec_module

        def exec_module(module: Any) -> None:
            with phases.phase(name) if name is not None else contextlib.nullcontext():
                execute(module)
            then(module)

        loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


def child(argv: list[str]) -> dict[str, float]:
    """Run ``mmctrl argv`` in this process; the seconds of each phase."""
    start = time.perf_counter()
    phases = _Phases()
    with phases.phase("import"):
        import mmctrl.cli as cli
        from mmctrl.kernels.family import numba_available

        numba_available()  # numba (imported by every command on the compiled path)
        from mmctrl.reports import figure_worker, report
        from mmctrl.studies import assembly, experiment
    phases.wrap(assembly, "build", "build")
    phases.wrap(experiment, "build", "build")  # the name run_scenario calls
    phases.wrap(experiment, "assemble", "build")
    if numba_available():
        from numba.core.dispatcher import Dispatcher

        phases.wrap(Dispatcher, "compile", "kernels")  # a cache load, or a compilation
    phases.wrap(experiment, "simulate", "simulation")
    phases.wrap(experiment, "write_results", "writing")
    phases.wrap(report, "write_report", "writing")
    # waiting for the figures' worker (or drawing them here) and writing them
    phases.wrap(figure_worker.FigureDrawer, "write", "figures")
    sys.meta_path.insert(
        0,
        _TimedImport(
            phases,
            "mmctrl.reports.plotting",
            "figures",
            lambda module: phases.wrap(module, "all_figures", "figures"),
        ),
    )
    sys.meta_path.insert(  # imported by compare --studies only (it imports multiprocessing)
        0,
        _TimedImport(
            phases,
            "mmctrl.studies.parameter",
            None,
            lambda module: phases.wrap(module, "run_studies", "studies"),
        ),
    )
    sys.argv = ["mmctrl", *argv]  # the console script's call: the program's command line
    with phases.phase("other"):
        code = cli.main()
    if code != 0:
        raise SystemExit(f"mmctrl {' '.join(argv)}: exit code {code}")
    seconds: dict[str, float] = dict(phases.seconds)
    # the figures' worker (reaped by the command): its CPU seconds are the figures'
    worker = resource.getrusage(resource.RUSAGE_CHILDREN)
    seconds["worker_cpu"] = worker.ru_utime + worker.ru_stime
    phases.cpu["figures"] += seconds["worker_cpu"]
    seconds.update({f"{k}_cpu": v for k, v in phases.cpu.items()})
    seconds["total"] = time.perf_counter() - start
    return seconds


def _children_cpu() -> float:
    """CPU seconds of this process's finished children (user and system)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def child_env(root: Path = ROOT) -> dict[str, str]:
    """The children's environment: ``root``'s mmctrl first on the path, bytecode cached."""
    path = os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def compile_bytecode(root: Path = ROOT) -> None:
    """``root/mmctrl/``'s bytecode cache, written before the first measured process."""
    subprocess.run(
        [sys.executable, "-m", "compileall", "-q", str(root / "mmctrl")],
        check=True,
        env=child_env(root),
        stdout=subprocess.DEVNULL,
        timeout=600,
    )


# ------------------------------------------------------------------ the parent process
def command_line(case: str, command: str, figures: bool, duration: float | None,
                 studies: bool, out: Path) -> list[str]:  # fmt: skip
    """The ``mmctrl`` arguments of one variant."""
    argv = [command, case, "--quiet", "--force", "--out", str(out)]
    if command == "run":
        argv += ["--controller", RUN_CONTROLLER.get(case, "ctc")]
    if studies:
        argv.append("--studies")
    if not figures:
        argv.append("--no-figures")
    if duration is not None:
        argv += ["--duration", str(duration)]
    return argv


def measure(argv: list[str], root: Path = ROOT) -> dict[str, float]:
    """One fresh process running ``mmctrl argv`` (``root``'s mmctrl): its phases, startup
    included."""
    start, start_cpu = time.perf_counter(), _children_cpu()
    done = subprocess.run(
        [sys.executable, __file__, "--child", json.dumps(argv)],
        capture_output=True,
        text=True,
        env=child_env(root),
        timeout=1800,
    )
    wall, cpu = time.perf_counter() - start, _children_cpu() - start_cpu
    if done.returncode != 0:
        raise SystemExit(done.stderr[-2000:])
    seconds = json.loads(done.stdout.strip().splitlines()[-1])
    seconds["startup"] = max(wall - seconds.pop("total"), 0.0)
    seconds["wall"] = wall
    billed = sum(seconds[f"{p}_cpu"] for p in PHASES if p != "startup")
    seconds["cpu"] = max(cpu, billed)
    seconds["startup_cpu"] = seconds["cpu"] - billed
    return seconds


def _summary(samples: list[dict[str, float]]) -> dict[str, Any]:
    keys = ("wall", "cpu", "worker_cpu", *PHASES, *(f"{p}_cpu" for p in PHASES))
    row: dict[str, Any] = {k: statistics.median(s[k] for s in samples) for k in keys}
    row["wall_range"] = [min(s["wall"] for s in samples), max(s["wall"] for s in samples)]
    row["overhead_s"] = statistics.median(s["wall"] - s["simulation"] for s in samples)
    row["overhead_cpu"] = statistics.median(s["cpu"] - s["simulation_cpu"] for s in samples)
    return row


def run_all(args: argparse.Namespace) -> dict[str, Any]:
    variants = []
    for case in args.cases:
        for command in args.commands:
            for figures in (True, False):
                variants.append((case, command, figures, False))
            if command == "compare" and args.studies:
                variants.append((case, command, False, True))
    samples: dict[tuple[Any, ...], list[dict[str, float]]] = {v: [] for v in variants}
    root = Path(args.root).resolve() if args.root else ROOT
    compile_bytecode(root)
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):  # interleaved: the load moves every variant alike
            for i, variant in enumerate(variants):
                case, command, figures, studies = variant
                out = Path(tmp) / str(i)
                samples[variant].append(
                    measure(command_line(case, command, figures, args.duration, studies, out), root)
                )
    results: dict[str, Any] = {}
    for (case, command, figures, studies), runs in samples.items():
        label = command + ("" if figures else " --no-figures") + (" --studies" if studies else "")
        results.setdefault(case, {})[label] = _summary(runs)
    targets = {}
    for case, rows in results.items():
        row = rows.get("compare --no-figures")
        if row is not None:
            targets[case] = {
                "overhead_cpu": row["overhead_cpu"],
                "target": OVERHEAD_TARGET,
                "met": row["overhead_cpu"] <= OVERHEAD_TARGET,
            }
    for rows in results.values():
        for command in args.commands:
            with_figures, without = rows.get(command), rows.get(f"{command} --no-figures")
            if with_figures and without:
                with_figures["figures_ratio"] = with_figures["wall"] / without["wall"]
                with_figures["figures_ratio_cpu"] = with_figures["cpu"] / without["cpu"]
    from _timing import machine_info

    return {
        "machine": machine_info(),
        "root": str(root),
        "repeat": args.repeat,
        "results": results,
        "overhead_target": targets,
    }


def print_table(data: dict[str, Any]) -> None:
    m = data["machine"]
    print(f"{m['cpu']}, {m['cores']} cores, load {m['load_average_1min']}; "
          f"median of {data['repeat']} processes per command [s]")  # fmt: skip
    head = ["case", "command", "wall", "range", *PHASES, "overhead", "figs ratio"]
    head += ["cpu", *(f"{p} cpu" for p in PHASES), "overhead cpu", "figs ratio cpu"]
    print(" | ".join(head))
    for case, rows in data["results"].items():
        for label, row in rows.items():
            cells = [case, label, f"{row['wall']:.2f}"]
            cells.append("{:.2f}-{:.2f}".format(*row["wall_range"]))
            cells += [f"{row[p]:.2f}" for p in PHASES]
            cells.append(f"{row['overhead_s']:.2f}")
            ratio = row.get("figures_ratio")
            cells.append("" if ratio is None else f"{ratio:.2f}")
            cells.append(f"{row['cpu']:.2f}")
            cells += [f"{row[f'{p}_cpu']:.2f}" for p in PHASES]
            cells.append(f"{row['overhead_cpu']:.2f}")
            ratio = row.get("figures_ratio_cpu")
            cells.append("" if ratio is None else f"{ratio:.2f}")
            print(" | ".join(cells))
    for case, check in data["overhead_target"].items():
        verdict = "met" if check["met"] else "NOT met"
        print(
            f"{case}: compare --no-figures spends {check['overhead_cpu']:.2f} s of CPU beyond "
            f"its closed loops (target {check['target']:.1f} s, issue 27): {verdict}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", default=["case-a", "case-b"])
    parser.add_argument("--commands", nargs="+", default=["run", "compare"],
                        choices=["run", "compare"])  # fmt: skip
    parser.add_argument("--repeat", type=int, default=3, help="processes per command")
    parser.add_argument("--duration", type=float, help="shorten the scenarios [s]")
    parser.add_argument("--studies", action="store_true", help="also compare --studies")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--root",
        help="measure the mmctrl of another checkout (e.g. a git worktree of an older "
        "commit, after its own `mmctrl warmup`) with this benchmark's phases",
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        print(json.dumps(child(json.loads(args.child))))
        return 0
    data = run_all(args)
    if args.json:
        print(json.dumps(data))
    else:
        print_table(data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
