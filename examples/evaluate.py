"""Evaluate a trained policy, or the Ego-graph planner, on held-out Husky test trials.

    python examples/evaluate.py --run-dir runs/<run_name>            # a --save-model run
    python examples/evaluate.py --planner ego-graph --env-id cce/HuskyUneven-v0 \\
        --output-dir runs/ego-graph-uneven

Runs ``--episodes`` trials (default 100, the paper's count) with goals 10 m away, on terrain
seeds never used in training (uneven), with the policy's deterministic mean action. Writes
``eval.json`` (the summary, every trial, the paths of the first trials) and ``eval.md``
(a table) to the output folder and prints the table: success rate (SR), path length over
successful trials (PL), elevation cost (EC) and flip rate.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tqdm import tqdm

from cce_envs.ego_graph import EgoGraphPlanner
from cce_envs.evaluation import (
    HUSKY_IDS,
    as_json,
    evaluate,
    evaluation_trials,
    markdown_table,
    space_mismatch,
    summarize,
)
from cce_envs.plotting import plot_trials
from cce_experiments.formats import (
    PLANNER_LABEL,
    load_policy,
    policy_label,
    why_unwritable,
    write_evaluation,
)


def output_folder_problem(folder: Path) -> str | None:
    """Why the results cannot be written into ``folder`` (created if need be), or None."""
    if folder.exists() and not folder.is_dir():
        return "is a file; it must be a folder"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        return "cannot be created: a file stands where one of its folders belongs"
    except PermissionError as error:
        return f"cannot be created ({error.strerror})"
    why = why_unwritable(folder)
    return None if why is None else f"cannot be written ({why})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--run-dir", type=Path, help="a training run holding policy.pt")
    source.add_argument("--planner", choices=["ego-graph"], help="evaluate a planner instead")
    parser.add_argument("--env-id", choices=HUSKY_IDS,
                        help="default: the env the policy was trained on (required with "
                             "--planner)")
    parser.add_argument("--episodes", type=int, default=100, help="test trials")
    parser.add_argument("--seed", type=int, default=10_000,
                        help="selects the trials (>= 0); the same seed gives every method the "
                             "same, and consecutive seeds meet disjoint test terrains (uneven)")
    parser.add_argument("--terrain-seed", type=int, default=None,
                        help="run every trial on this terrain (uneven; default: a different "
                             "held-out terrain per trial)")
    parser.add_argument("--record-paths", type=int, default=3,
                        help="trials whose paths are saved, for figures")
    parser.add_argument("--figure", type=Path, default=None,
                        help="also draw the recorded test paths (--record-paths trials, each "
                             "over its terrain) into this image (.png, .pdf, .svg, ...)")
    parser.add_argument("--output-dir", type=Path,
                        help="where eval.json/eval.md go (default: --run-dir; required with "
                             "--planner)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    # Every input is checked here, before the first trial: nothing fails after the work.
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.seed < 0:
        parser.error(f"--seed must be >= 0, got {args.seed}")
    if args.record_paths < 0:
        parser.error(f"--record-paths must be >= 0, got {args.record_paths}")
    if args.figure is not None:
        if args.record_paths < 1:
            parser.error("--figure draws the recorded paths: --record-paths must be >= 1")
        if args.figure.is_dir():
            parser.error(f"--figure {args.figure} is a folder; it must name an image file")
        from matplotlib.backend_bases import FigureCanvasBase

        kinds = FigureCanvasBase.get_supported_filetypes()
        if args.figure.suffix.lower().lstrip(".") not in kinds:
            parser.error(f"--figure {args.figure}: matplotlib writes "
                         f"{', '.join('.' + kind for kind in sorted(kinds))}; the file name "
                         "must end in one of them")

    if args.run_dir is not None:
        if args.run_dir.is_file():
            parser.error(f"--run-dir {args.run_dir} is a file: pass the run's folder, the one "
                         f"holding policy.pt (--run-dir {args.run_dir.parent})")
        try:
            policy = load_policy(args.run_dir)
        except (FileNotFoundError, ValueError) as error:
            parser.error(f"--run-dir {args.run_dir}: {error} (train with --save-model)")
        env_id = args.env_id or policy.env_id
        if env_id not in HUSKY_IDS:
            parser.error(f"the policy was trained on {env_id!r}; evaluation runs on {HUSKY_IDS}")
        if mismatch := space_mismatch(env_id, policy.observation_shape,
                                      policy.action_low.shape):
            parser.error(f"--run-dir {args.run_dir}: {mismatch}")
        label = policy_label(policy.algo, args.run_dir.resolve().name)
        def make_policy(env):  # a trained policy does not need the env
            return policy
    else:
        if args.env_id is None:
            parser.error("--planner needs --env-id")
        if args.output_dir is None:
            parser.error("--planner needs --output-dir (it has no run folder to write into)")
        env_id, label = args.env_id, PLANNER_LABEL
        def make_policy(env):
            return EgoGraphPlanner(env.unwrapped)
    try:
        evaluation_trials(env_id, args.episodes, args.seed, args.terrain_seed)
    except ValueError as error:
        parser.error(str(error))
    output = args.output_dir or args.run_dir
    if problem := output_folder_problem(output):
        parser.error(f"{'--output-dir' if args.output_dir else '--run-dir'} {output} {problem}")
    if args.figure is not None and (problem := output_folder_problem(args.figure.parent)):
        parser.error(f"--figure {args.figure}: its folder {problem}")

    started = time.time()
    with tqdm(total=args.episodes, unit="trial", disable=args.no_progress or None,
              desc=f"evaluating on {env_id}") as bar:
        results = evaluate(make_policy, env_id, episodes=args.episodes, seed=args.seed,
                           record_paths=args.record_paths, progress=lambda _: bar.update(),
                           terrain_seed=args.terrain_seed)
    summary = summarize(results)
    table = markdown_table(label, summary)
    write_evaluation(output, env_id=env_id, policy=label, seed=args.seed,
                     terrain_seed=args.terrain_seed, metrics=summary,
                     wall_time_s=time.time() - started, episodes=as_json(results))
    (output / "eval.md").write_text(f"Evaluation on {env_id}, seed {args.seed}\n\n{table}\n")
    print(table)
    if args.figure is not None:
        plot_trials(as_json(results)[:args.record_paths],
                    title=f"{label} on {env_id}: held-out test trials").savefig(args.figure,
                                                                                dpi=100)
        print(f"test paths: {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
