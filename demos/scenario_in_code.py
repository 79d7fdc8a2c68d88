"""Build a scenario in code (no TOML file) and simulate it with the lower-level API.

A figure-eight for the dual-arm robot with a payload on the right arm at 1 s; HSMNN
tracks it while the arms hold a pose.

    python demos/scenario_in_code.py [--duration 6]
"""

from __future__ import annotations

import argparse

import numpy as np

import mmctrl


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=6.0)
    args = parser.parse_args()

    scenario = mmctrl.Scenario.from_dict(
        {
            "name": "figure-eight",
            "duration": args.duration,
            "dt": 0.001,
            "seed": 1,
            "robot": {"urdf": "dual-arm"},
            "reference": {
                "base": {"type": "lemniscate", "center": [0.0, 0.0], "size": 2.0, "period": 12.0},
                "arms": {"right": {"offset": [-0.5, 0.8]}, "left": {"offset": [-0.5, 0.8]}},
            },
            "initial": {"pose": [0.0, -0.3, 30.0], "arms": {"right": -0.4, "left": -0.4}},
            "uncertainty": [{"time": 1.0, "link_mass": {"right_arm_link2": 5.0}}],
            "controllers": {"hsmnn": {"kinematic": "tsai"}, "ctc": {"kinematic": "tsai"}},
        }
    )
    results = mmctrl.run_scenario(scenario)
    for name, result in results.items():
        log = result.log
        error = np.linalg.norm(log.ref_pose[-1, :2] - log.coords[-1, :2])
        print(f"{name}: final distance to the cart {error:.3g} m, metrics {result.metrics}")


if __name__ == "__main__":
    main()
