"""Case B of Cheng & Tsai: CTC, NN, SMNN and HSMNN on the Fierro-Lewis base.

python demos/case_b_base.py [--duration 10]
"""

from __future__ import annotations

import argparse

import mmctrl


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=None, help="override the horizon [s]")
    args = parser.parse_args()

    scenario = mmctrl.load_scenario("case-b")
    if args.duration is not None:
        scenario = scenario.with_value("duration", args.duration)
    results = mmctrl.run_scenario(scenario)  # every controller of the scenario
    ranking = sorted(results, key=lambda name: results[name].metrics["sse_position"])
    for name in ranking:
        m = results[name].metrics
        print(f"{name:>6}: SSE position {m['sse_position']:.4g}, effort {m['effort']:.4g}")
    print(f"lowest position SSE: {ranking[0]}")


if __name__ == "__main__":
    main()
