"""Monte Carlo sweeps: many random variants of a scenario, every controller on each.

A sweep draws ``samples`` variants of a scenario, each with the values at some dotted
keys (``uncertainty.0.link_mass.base_link``, ``controllers.hsmnn.k_v``,
``initial.pose.2``) drawn from a distribution (``uniform(a, b)``, ``normal(mu, sigma)``,
``choice(a, b, ...)``), and runs every chosen controller on every variant. The draws are
seeded (:func:`plan_samples`), and every controller sees the same variants, so the
comparisons are paired::

    from mmctrl.studies.scenario import load_scenario
    from mmctrl.studies.sweep import run_sweep

    result = run_sweep(
        load_scenario("case-b").with_value("duration", 2.0),
        {"uncertainty.0.link_mass.base_link": "uniform(0, 40)"},
        200,
        ["ctc", "hsmnn"],
        out="results/sweep",
    )
    print(result.summary["comparisons"][0]["verdict"])

One task is one (sample, controller) pair, run by :func:`run_task` (the one function both
engines call). The engine is local worker processes (:class:`ProcessPoolExecutor`,
``workers``, default all cores) or a Dask distributed cluster (``scheduler`` =
``tcp://HOST:PORT``, package ``distributed``); nothing else differs. A task ships the
scenario table (a plain dict) and the sample's values, never a log back, only metrics.

Files in ``out``:

* ``sweep.json``: the sweep's spec (scenario, its table's hash, vary, samples, seed,
  controllers; for the record also its duration, dt and ``overrides``, the values fixed
  by ``--set`` and ``--duration``). A folder holding another spec is refused unless
  ``overwrite``; the same spec with more samples or more controllers extends the sweep
  (sample ``i`` has the same values whatever the number of samples, see
  :func:`plan_samples`), runs only the new pairs and keeps every row done.
* ``runs.csv``: the tidy table, one row per (sample, controller): ``sample``,
  ``controller``, each varied key's value, ``sse_position``, ``sse_velocity``,
  ``effort``, ``final_position_error``, ``t_end`` (the simulated time reached),
  ``status`` (``ok``, ``diverged`` or ``error``), ``message`` and ``wall_s``. Rows are
  appended (and flushed) as runs finish, so an interrupted sweep keeps them; running the
  same sweep again skips the pairs already done (a torn last line is dropped). At the
  end the table is rewritten sorted by (sample, controller order). A run whose worker
  process dies (the out-of-memory killer, a signal; a Dask ``KilledWorker``) is an
  ``error`` row naming the cause, and the sweep goes on; a resume does not run error
  rows again unless ``retry_errors`` (``--retry-errors``). Test hook:
  ``MMCTRL_SWEEP_TEST_KILL=SAMPLE:CONTROLLER`` in the environment makes the worker running
  that task kill itself (for the tests of this path only).
* ``runs.parquet`` (with ``parquet=True`` / ``--parquet``): the same final table with
  typed columns, for pandas, polars or DuckDB.
* ``summary.json``, ``report.md``, ``report.html`` and ``figures/``: see
  :mod:`mmctrl.studies.sweep.report`.

A drawn value the scenario refuses (a ``normal()`` tail giving a negative gain; the ends of
a ``uniform`` and the mean of a ``normal`` are checked before the sweep starts) is an
``error`` row whose message begins ``invalid draw:``; the summary counts these
(``invalid_draws``) and the other failed runs (``failed``), the report and the terminal say
so, and ``mmctrl sweep`` then exits with code 4 ("some runs were refused or failed": the
table, summary and report are written all the same).

The package, one job per module, each importing only from those before it:

* :mod:`~mmctrl.studies.sweep.distributions`: the distribution language
(:func:`parse_distribution`);
* :mod:`~mmctrl.studies.sweep.table`: the table's columns, CSV cells, resumable rows, Parquet;
* :mod:`~mmctrl.studies.sweep.plan`: keys checked against the scenario, seeded lazy draws;
* :mod:`~mmctrl.studies.sweep.spec`: ``sweep.json``, resume checks, the folder's lock;
* :mod:`~mmctrl.studies.sweep.engines`: one task (:func:`run_task`), local processes and Dask;
* :mod:`~mmctrl.studies.sweep.report`: summary, report and figures;
* :mod:`~mmctrl.studies.sweep.run`: :func:`run_sweep`, which ties them together.

The command line (``mmctrl sweep``) is in :mod:`mmctrl.cli`.
"""

from __future__ import annotations

from .distributions import Distribution, parse_distribution, parse_vary
from .engines import SweepTask, run_task
from .plan import iter_samples, plan_samples, validate_key
from .run import SweepResult, run_sweep, sweep_outputs
from .spec import read_table
from .table import METRICS, SweepError, write_parquet

__all__ = [
    "METRICS",
    "Distribution",
    "SweepError",
    "SweepResult",
    "SweepTask",
    "parse_distribution",
    "parse_vary",
    "iter_samples",
    "plan_samples",
    "write_parquet",
    "read_table",
    "run_sweep",
    "sweep_outputs",
    "run_task",
    "validate_key",
]
