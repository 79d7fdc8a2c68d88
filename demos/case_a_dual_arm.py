"""Case A of Cheng & Tsai: HSMNN against backstepping on the dual-arm robot.

python demos/case_a_dual_arm.py [--duration 20] [--out results/demo-case-a]
"""

from __future__ import annotations

import argparse

import mmctrl
from mmctrl.reports.report import write_report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=None, help="override the horizon [s]")
    parser.add_argument("--out", default="results/demo-case-a")
    args = parser.parse_args()

    scenario = mmctrl.load_scenario("case-a")
    if args.duration is not None:
        scenario = scenario.with_value("duration", args.duration)
    results = mmctrl.run_scenario(scenario, ["hsmnn", "bsc"])
    written = mmctrl.write_results(scenario, results, args.out)
    figures = {k: v for k, v in written.items() if k.endswith(".png")}
    _, html = write_report(scenario, results, args.out, figures)
    for name, result in results.items():
        m = result.metrics
        print(f"{name}: SSE position {m['sse_position']:.4g}, SSE velocity {m['sse_velocity']:.4g}")
    print(f"report: {html}")


if __name__ == "__main__":
    main()
