"""Evaluate a trained policy on its env, or the Ego-graph planner on held-out Husky trials.

    python examples/evaluate.py --run-dir runs/<run_name>            # a --save-model run
    python examples/evaluate.py --planner ego-graph --env-id cce/HuskyUneven-v0 \\
        --output-dir runs/ego-graph-uneven

On a Husky env: ``--episodes`` trials (default 100, the paper's count) with goals 10 m away,
on terrain seeds never used in training (uneven); the table gives success rate (SR), path
length over successful trials (PL), elevation cost (EC) and flip rate. On any other env: the
env rebuilt from the run's args.json as training built it (env id, env kwargs, the step limit
T, flattened observations), ``--episodes`` seeded episodes; the table gives their return,
length and success rate (where the env reports success: info ``is_success``, else
``success``, or the run's own success key). The policy is the run's deterministic one.
Writes ``eval.json`` (the metrics and every episode; format: docs/api/formats.md) and
``eval.md`` (the table) to the output folder and prints the table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
from tqdm import tqdm

from cce_envs.ego_graph import EgoGraphPlanner
from cce_envs.evaluation import (
    HUSKY_IDS,
    as_json,
    episodes_table,
    evaluate,
    evaluation_trials,
    markdown_table,
    policy_space_mismatch,
    run_episodes,
    space_mismatch,
    summarize,
    summarize_episodes,
)
from cce_envs.plotting import plot_trials
from cce_experiments.formats import (
    PLANNER_LABEL,
    load_policy,
    make_run_env,
    policy_label,
    run_env_kwargs,
    why_unwritable,
    write_evaluation,
)
from cce_wrappers.outcomes import success_keys

#: The flags that only the Husky's navigation trials have, with their defaults.
HUSKY_FLAGS = {"terrain_seed": None, "record_paths": None, "figure": None}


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
    source.add_argument("--planner", choices=["ego-graph"],
                        help="evaluate a planner instead (Husky envs)")
    parser.add_argument("--env-id",
                        help="default: the env the policy was trained on (required with "
                             f"--planner: one of {', '.join(HUSKY_IDS)}); another env is "
                             "built with the run's env kwargs, T and flattening")
    parser.add_argument("--episodes", type=int, default=100, help="test trials (episodes)")
    parser.add_argument("--seed", type=int, default=10_000,
                        help="selects the trials (>= 0): episode i resets with seed "
                             "seed * 1000 + i; the same seed gives every method the same, and "
                             "consecutive seeds meet disjoint test terrains (uneven)")
    parser.add_argument("--success-key", action="append", default=None, metavar="KEY",
                        help="info key of an episode's success at its last step (repeat to "
                             "read several, in order; not on the Husky, whose navigation "
                             "records it); default: the run's success key, else is_success, "
                             "then success")
    parser.add_argument("--terrain-seed", type=int, default=None,
                        help="run every trial on this terrain (Husky uneven; default: a "
                             "different held-out terrain per trial)")
    parser.add_argument("--record-paths", type=int, default=None,
                        help="trials whose paths are saved, for figures (Husky; default 3)")
    parser.add_argument("--figure", type=Path, default=None,
                        help="also draw the recorded test paths (--record-paths trials, each "
                             "over its terrain) into this image (.png, .pdf, .svg, ...; Husky)")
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
    policy = None
    if args.run_dir is not None:
        if args.run_dir.is_file():
            parser.error(f"--run-dir {args.run_dir} is a file: pass the run's folder, the one "
                         f"holding policy.pt (--run-dir {args.run_dir.parent})")
        try:
            policy = load_policy(args.run_dir)
        except (FileNotFoundError, ValueError) as error:
            parser.error(f"--run-dir {args.run_dir}: {error} (train with --save-model)")
        env_id = args.env_id or policy.env_id
    elif args.env_id is None:
        parser.error("--planner needs --env-id")
    else:
        env_id = args.env_id
    if env_id in HUSKY_IDS:
        return evaluate_husky(parser, args, env_id, policy)
    if policy is None:
        parser.error(f"--planner ego-graph plans on the Husky: --env-id must be one of "
                     f"{', '.join(HUSKY_IDS)}, got {env_id!r}")
    return evaluate_any_env(parser, args, env_id, policy)


def checked_output(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Path:
    """The output folder, created, or the parser's error if nothing can be written there."""
    output = args.output_dir or args.run_dir
    if output is None:
        parser.error("--planner needs --output-dir (it has no run folder to write into)")
    if problem := output_folder_problem(output):
        parser.error(f"{'--output-dir' if args.output_dir else '--run-dir'} {output} {problem}")
    return output


def evaluate_any_env(parser: argparse.ArgumentParser, args: argparse.Namespace, env_id: str,
                     policy) -> int:
    """A policy on any env but the Husky: return, length and success of seeded episodes."""
    husky_only = [f"--{flag.replace('_', '-')}" for flag, default in HUSKY_FLAGS.items()
                  if getattr(args, flag) != default]
    if husky_only:
        parser.error(f"{', '.join(husky_only)} {'applies' if len(husky_only) == 1 else 'apply'}"
                     f" to the Husky's navigation trials only ({', '.join(HUSKY_IDS)}), not "
                     f"to {env_id}")
    try:
        keys = success_keys(args.success_key or policy.args.get("success_key"))
    except TypeError as error:
        parser.error(f"the run's success_key: {error}")
    run = f"--run-dir {args.run_dir}"
    try:
        env = make_run_env(policy.args, env_id)
    except (gym.error.Error, ImportError, TypeError, ValueError, KeyError,
            AssertionError) as error:
        reason = " ".join(f"{type(error).__name__}: {error}".split())  # one line
        parser.error(f"{run}: cannot build {env_id} as the run did (env kwargs "
                     f"{policy.args.get('env_kwargs', '{}')}, T "
                     f"{policy.args.get('max_episode_steps')}): {reason}")
    try:
        if env.spec is None or env.spec.max_episode_steps is None:
            parser.error(f"{run}: {env_id} has no step limit, and the run records none "
                         "(max_episode_steps): an episode might never end")
        if mismatch := policy_space_mismatch(policy, env):
            parser.error(f"{run}: {mismatch}")
        output = checked_output(parser, args)
        label = policy_label(policy.algo, args.run_dir.resolve().name)
        started = time.time()
        with tqdm(total=args.episodes, unit="episode", disable=args.no_progress or None,
                  desc=f"evaluating on {env_id}") as bar:
            outcomes = run_episodes(policy, env, args.episodes, args.seed, success_key=keys,
                                    progress=lambda _: bar.update())
        built = {"max_episode_steps": env.spec.max_episode_steps,
                 "env_kwargs": run_env_kwargs(policy.args),
                 "flatten_obs": bool(policy.args.get("flatten_obs", False)),
                 "success_key": list(keys)}
    finally:
        env.close()
    summary = summarize_episodes(outcomes)
    table = episodes_table(label, summary)
    write_evaluation(output, env_id=env_id, policy=label, seed=args.seed, terrain_seed=None,
                     metrics=summary, wall_time_s=time.time() - started,
                     episodes=[outcome.as_json() for outcome in outcomes], env=built)
    (output / "eval.md").write_text(f"Evaluation on {env_id}, seed {args.seed}\n\n{table}\n")
    print(table)
    return 0


def evaluate_husky(parser: argparse.ArgumentParser, args: argparse.Namespace, env_id: str,
                   policy) -> int:
    """A policy or the planner on the Husky's held-out navigation trials."""
    if args.success_key is not None:
        parser.error("--success-key does not apply to the Husky: its navigation records "
                     "success itself")
    record_paths = 3 if args.record_paths is None else args.record_paths
    if record_paths < 0:
        parser.error(f"--record-paths must be >= 0, got {record_paths}")
    if args.figure is not None:
        if record_paths < 1:
            parser.error("--figure draws the recorded paths: --record-paths must be >= 1")
        if args.figure.is_dir():
            parser.error(f"--figure {args.figure} is a folder; it must name an image file")
        from matplotlib.backend_bases import FigureCanvasBase

        kinds = FigureCanvasBase.get_supported_filetypes()
        if args.figure.suffix.lower().lstrip(".") not in kinds:
            parser.error(f"--figure {args.figure}: matplotlib writes "
                         f"{', '.join('.' + kind for kind in sorted(kinds))}; the file name "
                         "must end in one of them")
    if policy is not None:
        if mismatch := space_mismatch(env_id, policy.observation_shape,
                                      policy.action_low.shape):
            parser.error(f"--run-dir {args.run_dir}: {mismatch}")
        label = policy_label(policy.algo, args.run_dir.resolve().name)
        def make_policy(env):  # a trained policy does not need the env
            return policy
    else:
        label = PLANNER_LABEL
        def make_policy(env):
            return EgoGraphPlanner(env.unwrapped)
    try:
        evaluation_trials(env_id, args.episodes, args.seed, args.terrain_seed)
    except ValueError as error:
        parser.error(str(error))
    output = checked_output(parser, args)
    if args.figure is not None and (problem := output_folder_problem(args.figure.parent)):
        parser.error(f"--figure {args.figure}: its folder {problem}")

    started = time.time()
    with tqdm(total=args.episodes, unit="trial", disable=args.no_progress or None,
              desc=f"evaluating on {env_id}") as bar:
        results = evaluate(make_policy, env_id, episodes=args.episodes, seed=args.seed,
                           record_paths=record_paths, progress=lambda _: bar.update(),
                           terrain_seed=args.terrain_seed)
    summary = summarize(results)
    table = markdown_table(label, summary)
    write_evaluation(output, env_id=env_id, policy=label, seed=args.seed,
                     terrain_seed=args.terrain_seed, metrics=summary,
                     wall_time_s=time.time() - started, episodes=as_json(results))
    (output / "eval.md").write_text(f"Evaluation on {env_id}, seed {args.seed}\n\n{table}\n")
    print(table)
    if args.figure is not None:
        plot_trials(as_json(results)[:record_paths],
                    title=f"{label} on {env_id}: held-out test trials").savefig(args.figure,
                                                                                dpi=100)
        print(f"test paths: {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
