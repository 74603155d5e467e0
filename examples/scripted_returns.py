"""Returns of three scripted Husky policies under the paper's reward and under ``"arrival"``.

    python examples/scripted_returns.py --episodes 20

The policies (``omega = clip(2 zeta_goal)`` steers towards the goal in all three):

- ``drive``: full speed to the goal (the straight-line driver);
- ``park``: the same until half-way (``d_goal <= 0.5``), then stop and keep facing the goal;
- ``turn``: never drive, only turn to face the goal and stand.

Each episode (seeds ``0..episodes-1``, the same start and goal for every policy) is run once
per reward. The table compares the policies on the episodes where the driver arrives (a
reward that makes arriving pay must rank ``drive`` first there); ``drive/park`` and
``drive/turn`` are the ratios of the mean returns. docs/environments.md quotes the table.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from cce_experiments.scripted import POLICIES, measure


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args(argv)
    print("| terrain | reward | driver arrives | drive | park | turn | drive/park | drive/turn |")
    print("|---|---|---|---|---|---|---|---|")
    for terrain in ("even", "uneven"):
        for reward in ("paper", "arrival"):
            runs = measure(terrain, reward, args.episodes)
            arrived = [i for i, (_, success) in enumerate(runs["drive"]) if success]
            means = {name: float(np.mean([runs[name][i][0] for i in arrived]))
                     for name in POLICIES}
            print(f"| {terrain} | {reward} | {len(arrived)}/{args.episodes} | "
                  f"{means['drive']:.0f} | {means['park']:.0f} | {means['turn']:.0f} | "
                  f"{means['drive'] / means['park']:.2f} | "
                  f"{means['drive'] / means['turn']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
