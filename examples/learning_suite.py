"""Learning evidence: the learners of ``algos/`` on a suite of sparse-reward goal envs.

    python examples/learning_suite.py --dry-run       # the runs and their projected cost
    python examples/learning_suite.py --jobs 2        # run what is missing (resumable)
    python examples/learning_suite.py --report        # docs/learning_suite.md and .json
    python examples/learning_suite.py --random-policy 2000   # each env's random success

Every (env, algorithm, method, seed) trains ``algos/<algo>.py`` in a subprocess with the
script's defaults except ``--env-id --total-episodes --max-episode-steps --k0 --alpha --seed
--threads 1 --no-progress --output-dir --run-name`` (and ``--trajectory fixed
--fixed-length K`` for the fixed-K baseline), on a budget of E * T = 6e4 steps. The envs are
``cce_envs.sparse_goals``'s, none of them the paper's; per env (T its time limit):

- E = 6e4 / T episodes; CCE with k0 = T / 10 (short trajectories, frequent updates, while
  the policy is uncertain) and alpha = 2 T (a confident policy's K_c passes T, i.e. one update
  per episode, once its entropy has fallen to about half of H_0); fixed K = T (one update per
  episode, the usual episodic baseline).

Side by side (method ``cleanrl-settings``), on the envs that run under Gymnasium 0.29: our
PPO at CleanRL's settings (the flags ``algos/ppo.py``'s docstring lists) for E episodes, i.e.
at most 6e4 steps, and (``--cleanrl``, the default) CleanRL's ``ppo_continuous_action.py``,
unmodified, for 6e4 steps (``--total-timesteps``: its budget is in steps). CleanRL is not
part of the project; it needs:

- a checkout of CleanRL (https://github.com/vwxyzjn/cleanrl) at commit fe8d8a0, given as
  ``--cleanrl-dir DIR`` or the environment variable ``CLEANRL_DIR`` (the flag wins); without
  either, a command that would run CleanRL stops with an error naming both;
- its own venv, since CleanRL's scripts break on Gymnasium 1.x (``--cleanrl-python``, default
  ``.venv-cleanrl/bin/python``): ``python3.11 -m venv .venv-cleanrl`` and
  ``.venv-cleanrl/bin/pip install gymnasium==0.29.1 "numpy<2" torch==2.13.0 tyro
  tensorboard``. Without that venv the CleanRL runs are skipped with a message.

A tiny launcher makes ``envs/`` importable as ``cce_envs`` (which registers the suite's ids)
and runs the script in the run folder, with ``--no-cuda``; its per-episode returns are parsed
from its stdout (reward is 1 only on success, so success = return > 0).

Runs go to ``results/learning_suite/runs/<algo>__<env>__<method>__s<seed>/``; a run is
finished when its ``summary.json`` exists (format: ``cce_experiments.formats``), and a rerun
skips finished runs. ``summary.json`` and ``run.json`` are committed (``.gitignore``),
``log.txt`` is not, and the TensorBoard files are deleted (``per_episode`` has the curves).
The report gives, per (env, algo, method), the success rate over the last 50 training
episodes and over all of them, as IQM over seeds with a 95 % stratified-bootstrap CI
(``cce_experiments.stats``), the seeds found, the mean samples used, and the runs still
missing. The report also has the Stable-Baselines3 rows (``sb3-ppo``, ``sb3-sac``: ``cce_sb3`` at
SB3's defaults, CCE and fixed K, same envs, budgets, k0, alpha and fixed K) from
``examples/sb3_learning_suite.py``'s runs in ``results/sb3_suite`` (``--no-sb3``: without
them). The runner and the report are ``cce_experiments.suite``; this is its command line. The table
lives in ``docs/learning_suite.md`` only: ``--readme``, which used to copy it into the README,
is refused with a message that says to use ``--report``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from cce_experiments import ROOT
from cce_experiments.suite import (
    ALGOS,
    CLEANRL_ALGO,
    CLEANRL_COMMIT,
    CLEANRL_DIR_VARIABLE,
    CLEANRL_PYTHON,
    CLEANRL_SCRIPT,
    DOCS,
    METHODS,
    RESULTS,
    SB3_RESULTS,
    SEEDS,
    SIDE_BY_SIDE,
    SUITE,
    Selection,
    build_report,
    build_runs,
    cleanrl_checkout_error,
    cleanrl_venv_missing,
    dry_run,
    random_policy_success,
    run_all,
    write_report,
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--envs", nargs="+", choices=list(SUITE), default=list(SUITE),
                        metavar="ENV_ID", help=f"default: all of {', '.join(SUITE)}")
    parser.add_argument("--algos", nargs="+", choices=ALGOS, default=list(ALGOS))
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS),
                        help=f"trajectory methods; {SIDE_BY_SIDE}: PPO only, on the envs "
                             "CleanRL runs on, side by side with CleanRL's (default: all)")
    parser.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    parser.add_argument("--episodes", type=int, default=None,
                        help="episodes per run instead of 6e4 / T, for smoke tests (CleanRL "
                             "gets episodes x T steps); give them another --results-dir, since "
                             "a run with a summary.json counts as finished")
    parser.add_argument("--cleanrl", action=argparse.BooleanOptionalAction, default=True,
                        help=f"run CleanRL's PPO for the {SIDE_BY_SIDE} side by side "
                             "(default: on; skipped with a message when its venv is missing)")
    checkout = os.environ.get(CLEANRL_DIR_VARIABLE)
    parser.add_argument("--cleanrl-dir", type=Path, default=Path(checkout) if checkout else None,
                        help=f"CleanRL's checkout (a clone of CleanRL at {CLEANRL_COMMIT[:7]}, "
                             f"holding {CLEANRL_SCRIPT}); default: the environment variable "
                             f"{CLEANRL_DIR_VARIABLE}. Needed only to run CleanRL's side by "
                             "side (not for --report)")
    parser.add_argument("--cleanrl-python", type=Path, default=CLEANRL_PYTHON,
                        help="the interpreter of CleanRL's Gymnasium 0.29 venv (default: "
                             ".venv-cleanrl/bin/python; how to make it: the epilog)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel runs (default: 1)")
    parser.add_argument("--results-dir", type=Path, default=RESULTS,
                        help="where runs/ goes (default: results/learning_suite)")
    parser.add_argument("--sb3", action=argparse.BooleanOptionalAction, default=True,
                        help="report the Stable-Baselines3 rows (sb3-ppo, sb3-sac) beside "
                             "ours, from examples/sb3_learning_suite.py's runs (default: on)")
    parser.add_argument("--sb3-results-dir", type=Path, default=SB3_RESULTS,
                        help="where those runs are (default: results/sb3_suite)")
    parser.add_argument("--report-dir", type=Path, default=DOCS,
                        help="where --report writes learning_suite.md/.json (default: docs)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--dry-run", action="store_true",
                      help="list the runs and their projected cost, run nothing")
    mode.add_argument("--report", action="store_true",
                      help="write the table from the finished runs, run nothing")
    mode.add_argument("--readme", type=Path, nargs="?", const=ROOT / "README.md", default=None,
                      help="refused: the table is no longer copied into the README; use "
                           "--report (docs/learning_suite.md)")
    mode.add_argument("--random-policy", type=int, metavar="EPISODES", default=None,
                      help="measure the selected envs' success rate under the initial policy "
                           "(clipped standard Gaussian actions) over EPISODES episodes")
    args = parser.parse_args(argv)
    if args.readme is not None:
        parser.error("--readme no longer writes into the README: the learning-suite table "
                     "lives in docs/learning_suite.md only; use --report")
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.episodes is not None and args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")

    selection = Selection(tuple(args.envs), tuple(args.algos), tuple(args.methods),
                          tuple(args.seeds), args.episodes, args.cleanrl,
                          args.cleanrl_dir.resolve() if args.cleanrl_dir else None,
                          args.cleanrl_python)
    if args.random_policy is not None:
        for env_id in args.envs:
            rate = random_policy_success(env_id, args.random_policy)
            half_width = 1.96 * math.sqrt(rate * (1 - rate) / args.random_policy)
            print(f"{env_id}: {100 * rate:.2f} % +- {100 * half_width:.2f} of "
                  f"{args.random_policy} episodes (documented: "
                  f"{100 * SUITE[env_id].random_success:.1f} %)")
        return 0
    runs_dir = args.results_dir / "runs"
    runs = build_runs(selection, runs_dir)
    if args.report:
        report = build_report(runs, runs_dir, args.sb3_results_dir if args.sb3 else None)
        print(write_report(report, args.report_dir))
        return 0
    if any(run.algo == CLEANRL_ALGO for run in runs):
        if reason := cleanrl_venv_missing(selection):
            print(f"skipping CleanRL's runs: {reason}")
            runs = [run for run in runs if run.algo != CLEANRL_ALGO]
        elif reason := cleanrl_checkout_error(selection):
            parser.error(reason)
    if args.dry_run:
        dry_run(runs, selection, args.jobs)
        return 0
    return run_all(runs, selection, args.jobs)


if __name__ == "__main__":
    sys.exit(main())
