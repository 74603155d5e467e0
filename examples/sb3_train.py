"""Train Stable-Baselines3 PPO or SAC with CCE, a fixed, random or max-entropy K: the run format.

    python examples/sb3_train.py --algo ppo --env-id cce/DoorKey5x5Flat-v0 --method cce --seed 0
    python examples/sb3_train.py --algo sac --env-id MountainCarContinuous-v0 --method fixed

The learner is ``cce_sb3.CCEPPO`` or ``cce_sb3.CCESAC`` on one code path for every method: the
env's outermost wrapper sets the trajectory lengths, and trajectories span episodes (a boundary
every K steps, counted across episode ends: SB3's own ``n_steps`` and ``train_freq``
rollouts). Methods:

- ``cce``: ``ConfidenceControlledExploration``, k0 and alpha by the project's rule from the
  env's T (``cce_wrappers.schedule_for_horizon``: T // 10 and 2 T) unless given;
- ``fixed``: ``FixedTrajectoryLength`` at the learner's usual K (the zoo's ``n_steps`` for
  PPO, ``train_freq`` for SAC), which CCEPPO and CCESAC train bit-identically to plain SB3
  (``tests/test_sb3.py``); ``--plain-sb3`` trains SB3's own ``PPO(n_steps=K)`` or
  ``SAC(train_freq=K)`` instead, through the same wrapper;
- ``random``: ``RandomTrajectoryLength``, MAC's geometric K = 2**J (``--random-law``);
- ``fixed-maxent``: ``fixed`` with the entropy coefficient raised by ``--ent-bonus``.

Settings: the SB3 zoo's published hyperparameters for the env where it publishes them
(``ZOO``: the zoo's ``hyperparams/ppo.yml`` and ``sac.yml``, with its observation
normalisation, ``VecNormalize``, and its number of envs), SB3's defaults otherwise. One torch
thread. The run folder ``<--output-dir>/<--run-name>/`` gets ``summary.json`` (format:
``cce_experiments.formats``), SB3's TensorBoard files and ``eval.json``: the final policy's
deterministic return, length and success (where the env reports it) in ``--eval-episodes``
episodes, the ``i``-th reset with seed ``--eval-seed * 1000 + i``, in the format
``examples/evaluate.py`` writes for any env. A line of progress every ``--progress-seconds``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from cce_envs.evaluation import run_episodes, summarize_episodes
from cce_experiments.formats import (
    EPISODE_KEYS,
    build_summary,
    env_name,
    episode_success,
    policy_label,
    summary_line,
    why_unwritable,
    write_evaluation,
    write_summary,
)
from cce_sb3 import CCEPPO, CCESAC
from cce_wrappers import (
    DEFAULT_SUCCESS_KEYS,
    POLICY_ENTROPY,
    TRAJECTORY_LENGTH,
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    RandomTrajectoryLength,
    TrajectoryBoundaryWrapper,
    diagonal_gaussian_entropy,
    schedule_for_horizon,
)

METHODS = ("cce", "fixed", "random", "fixed-maxent")
RUN_OUTPUTS = ("summary.json", "eval.json", "tensorboard_1")  # what a run writes in its folder
# The training scripts' log-std floor (cce_experiments.training.LOG_STD_MIN): its Gaussian's
# entropy is the entropy floor of a box of actions, as for our scripts.
FLOOR_LOG_STD = -5.0
FIXED_METHODS = ("fixed", "fixed-maxent")
ENT_BONUS = 0.01  # the grid's max-entropy coefficient (cce_experiments.plan.MAX_ENTROPY_COEF)


@dataclass(frozen=True)
class ZooSettings:
    """One entry of the SB3 zoo's hyperparameter files."""

    n_timesteps: int
    n_envs: int = 1
    normalize: bool = False  # VecNormalize (observations and rewards, the zoo's gamma)
    kwargs: dict[str, Any] = field(default_factory=dict)  # the algorithm's, as the zoo's

    def fixed_length(self, algo: str) -> int:
        """The learner's usual K: PPO's ``n_steps``, SAC's ``train_freq`` (SB3's defaults:
        2048 and 1 where the zoo sets none)."""
        return int(self.kwargs.get("n_steps" if algo == "ppo" else "train_freq",
                                   2048 if algo == "ppo" else 1))


#: The zoo's published settings (rl-baselines3-zoo, hyperparams/ppo.yml and sac.yml) for the
#: envs of the round beyond the paper; its DoorKey is MiniGrid-DoorKey-5x5-v0 in MiniGrid's
#: FlatObsWrapper, which cce/DoorKey5x5Flat-v0 is.
ZOO: dict[tuple[str, str], ZooSettings] = {
    ("ppo", "cce/DoorKey5x5Flat-v0"): ZooSettings(
        n_timesteps=100_000, n_envs=8, normalize=True,
        kwargs={"n_steps": 128, "batch_size": 64, "gae_lambda": 0.95, "gamma": 0.99,
                "n_epochs": 10, "ent_coef": 0.0, "learning_rate": 2.5e-4, "clip_range": 0.2}),
    ("ppo", "MountainCarContinuous-v0"): ZooSettings(
        n_timesteps=20_000, n_envs=1, normalize=True,
        kwargs={"batch_size": 256, "n_steps": 8, "gamma": 0.9999, "learning_rate": 7.77e-5,
                "ent_coef": 0.00429, "clip_range": 0.1, "n_epochs": 10, "gae_lambda": 0.9,
                "max_grad_norm": 5.0, "vf_coef": 0.19, "use_sde": True,
                "policy_kwargs": {"log_std_init": -3.29, "ortho_init": False}}),
    ("sac", "MountainCarContinuous-v0"): ZooSettings(
        n_timesteps=50_000, n_envs=1, normalize=False,
        kwargs={"learning_rate": 3e-4, "buffer_size": 50_000, "batch_size": 512,
                "ent_coef": 0.1, "train_freq": 32, "gradient_steps": 32, "gamma": 0.9999,
                "tau": 0.01, "learning_starts": 0, "use_sde": True,
                "policy_kwargs": {"log_std_init": -3.67, "net_arch": [64, 64]}}),
}
DEFAULT_TIMESTEPS = 100_000  # an env the zoo has no entry for


class ArgumentError(ValueError):
    """A bad command-line value (reported in one line, exit status 2)."""


def zoo_settings(algo: str, env_id: str) -> ZooSettings:
    """The zoo's settings for ``(algo, env_id)``; SB3's defaults (one env) for any other env."""
    return ZOO.get((algo, env_id), ZooSettings(n_timesteps=DEFAULT_TIMESTEPS))


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--algo", choices=["ppo", "sac"], required=True)
    parser.add_argument("--env-id", required=True,
                        help="gymnasium id (module:id imports the module first)")
    parser.add_argument("--method", choices=METHODS, default="cce")
    parser.add_argument("--seed", type=int, default=1, help="seed of everything, >= 0")
    parser.add_argument("--total-timesteps", type=int, default=None,
                        help="training samples (over all envs); default: the zoo's n_timesteps")
    parser.add_argument("--max-episode-steps", type=int, default=None,
                        help="T, the episode's step limit; default: the env's registered one")
    parser.add_argument("--env-kwargs", default="{}", help="JSON keyword arguments of gym.make")
    parser.add_argument("--k0", type=int, default=None, help="CCE's k0; default T // 10")
    parser.add_argument("--alpha", type=float, default=None, help="CCE's alpha; default 2 T")
    parser.add_argument("--fixed-length", type=int, default=None,
                        help="K of the fixed methods; default the learner's usual K (the "
                             "zoo's n_steps for PPO, train_freq for SAC)")
    parser.add_argument("--random-law", choices=["geometric", "uniform"], default="geometric",
                        help="--method random: MAC's K = 2**J, J ~ Geometric(1/2) capped at "
                             "log2 T; or uniform on k0..alpha")
    parser.add_argument("--ent-bonus", type=float, default=ENT_BONUS,
                        help="--method fixed-maxent: added to the learner's entropy "
                             "coefficient")
    parser.add_argument("--plain-sb3", action="store_true",
                        help="the fixed methods with SB3's own PPO / SAC (n_steps or "
                             "train_freq = K) instead of CCEPPO / CCESAC")
    parser.add_argument("--eval-episodes", type=int, default=100,
                        help="episodes of the final deterministic evaluation (0: none)")
    parser.add_argument("--eval-seed", type=int, default=None,
                        help="seed of the evaluation episodes; default 10000 + --seed")
    parser.add_argument("--output-dir", default="runs", help="parent of the run folder")
    parser.add_argument("--run-name", default=None,
                        help="the run folder's name; default <env>__sb3-<algo>__<method>__"
                             "<seed>__<unix time>")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an earlier run of that --run-name (its files first)")
    parser.add_argument("--progress-seconds", type=float, default=30.0,
                        help="a progress line every this many seconds (0: none)")
    args = parser.parse_args(argv)
    try:
        check_args(args)
    except ArgumentError as error:
        parser.error(str(error))
    return args


def check_args(args: argparse.Namespace) -> None:
    """Every value, the run folder and the env, before any work; fills in T, the budget, k0,
    alpha, the fixed K and the run name. Raises :class:`ArgumentError` with every error."""
    errors = []
    for flag in ("seed", "eval_episodes"):
        if getattr(args, flag) < 0:
            errors.append(f"--{flag.replace('_', '-')} must be >= 0, got {getattr(args, flag)}")
    for flag in ("total_timesteps", "k0", "fixed_length", "max_episode_steps"):
        value = getattr(args, flag)
        if value is not None and value < 1:
            errors.append(f"--{flag.replace('_', '-')} must be >= 1, got {value}")
    for flag in ("alpha", "ent_bonus", "progress_seconds"):
        value = getattr(args, flag)
        if value is not None and not (math.isfinite(value) and value >= 0):
            errors.append(f"--{flag.replace('_', '-')} must be finite and >= 0, got {value}")
    if args.plain_sb3 and args.method not in FIXED_METHODS:
        errors.append(f"--plain-sb3 trains SB3's own fixed-length rollouts: --method must be "
                      f"one of {FIXED_METHODS}, got {args.method!r}")
    try:
        if not isinstance(json.loads(args.env_kwargs), dict):
            raise ValueError("not an object")
    except ValueError as error:
        errors.append(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r} ({error})")
    if errors:
        raise ArgumentError("; ".join(errors))
    try:
        spec = gym.spec(env_name(args.env_id))
    except (gym.error.Error, ImportError) as error:
        raise ArgumentError(f"unknown --env-id {args.env_id!r}: {error}") from None
    args.max_episode_steps = args.max_episode_steps or spec.max_episode_steps
    if args.max_episode_steps is None:
        raise ArgumentError(f"--env-id {args.env_id!r} registers no step limit: pass "
                            "--max-episode-steps (T)")
    zoo = zoo_settings(args.algo, args.env_id)
    rule_k0, rule_alpha = schedule_for_horizon(args.max_episode_steps)
    args.k0 = rule_k0 if args.k0 is None else args.k0
    args.alpha = float(rule_alpha if args.alpha is None else args.alpha)
    if args.k0 > args.alpha:
        errors.append(f"--k0 ({args.k0}) must be <= --alpha ({args.alpha:g}): eq. 5 needs "
                      "alpha >= k0")
    args.fixed_length = args.fixed_length or zoo.fixed_length(args.algo)
    args.total_timesteps = args.total_timesteps or zoo.n_timesteps
    args.eval_seed = 10_000 + args.seed if args.eval_seed is None else args.eval_seed
    args.run_name = args.run_name or (f"{args.env_id.replace('/', '_').replace(':', '_')}__"
                                      f"sb3-{args.algo}__{args.method}__{args.seed}__"
                                      f"{int(time.time())}")
    errors += run_folder_errors(args)
    if not errors:
        try:
            env = make_base_env(args)
        except (TypeError, ValueError, KeyError, AssertionError, gym.error.Error) as error:
            reason = " ".join(f"{type(error).__name__}: {error}".split())
            raise ArgumentError(f"--env-kwargs {args.env_kwargs!r} must be keyword arguments "
                                f"that --env-id {args.env_id!r} accepts: gym.make raised "
                                f"{reason}") from None
        if isinstance(env.observation_space, gym.spaces.Dict):
            errors.append(f"--env-id {args.env_id!r} has Dict observations, which SB3's "
                          "MlpPolicy and the CCE probe cannot take: register it flattened "
                          "(gymnasium.wrappers.FlattenObservation)")
        env.close()
    if errors:
        raise ArgumentError("; ".join(errors))


def run_folder_errors(args: argparse.Namespace) -> list[str]:
    """The run folder ``<--output-dir>/<--run-name>`` must be a plain name inside
    --output-dir, writable, and hold no earlier run unless --overwrite (one run a folder)."""
    name = args.run_name
    if name in (".", "..") or any(sep and sep in name for sep in (os.sep, os.altsep, "\0")):
        return [f"--run-name must be a plain folder name inside --output-dir (not '.' or '..', "
                f"no path separator), got {name!r}"]
    folder = Path(args.output_dir) / name
    existing = next(path for path in (folder, *folder.parents) if path.exists())
    if not existing.is_dir():
        return [f"--output-dir {args.output_dir!r} / --run-name {name!r}: {str(existing)!r} is "
                "a file, where a folder belongs"]
    if why := why_unwritable(existing):
        return [f"--output-dir {args.output_dir!r} cannot be written ({why})"]
    earlier = earlier_run_files(folder)
    if earlier and not args.overwrite:
        return [f"--run-name {name!r} names an earlier run ({str(folder)!r} holds "
                f"{', '.join(path.name for path in earlier)}): pass --overwrite to replace it "
                "(its files are removed first), or choose another --run-name"]
    return []


def earlier_run_files(folder: Path) -> list[Path]:
    """What an earlier run of this script left in ``folder``: its result files and SB3's
    TensorBoard folder (others, such as the grid's ``log.txt``, are not a run's)."""
    if not folder.is_dir():
        return []
    return sorted(path for path in folder.iterdir() if path.name in RUN_OUTPUTS)


def make_base_env(args: argparse.Namespace) -> gym.Env:
    return gym.make(env_name(args.env_id), max_episode_steps=args.max_episode_steps,
                    **json.loads(args.env_kwargs))


def boundary_wrapper(args: argparse.Namespace) -> Callable[[gym.Env], TrajectoryBoundaryWrapper]:
    """The method's outermost wrapper: trajectories span episodes, as SB3's rollouts do."""
    span = {"boundary_at_episode_end": False, "max_episode_steps": args.max_episode_steps}
    if args.method == "cce":
        return lambda env: ConfidenceControlledExploration(
            env, k0=args.k0, alpha=args.alpha, entropy_floor=entropy_floor(env.action_space),
            **span)
    if args.method == "random":
        uniform = args.random_law == "uniform"
        return lambda env: RandomTrajectoryLength(
            env, args.random_law, k0=args.k0 if uniform else None,
            alpha=round(args.alpha) if uniform else None, seed=args.seed, **span)
    return lambda env: FixedTrajectoryLength(env, k=args.fixed_length, **span)


def entropy_floor(action_space: gym.Space) -> float:
    """The entropy eq. 5 measures from: 0 for discrete actions (a deterministic policy's),
    the Gaussian's at the scripts' log-std floor for a box (:data:`FLOOR_LOG_STD`)."""
    if isinstance(action_space, gym.spaces.Box):
        return float(diagonal_gaussian_entropy(np.full(action_space.shape[0], FLOOR_LOG_STD)))
    return 0.0


def make_vec_env(args: argparse.Namespace, zoo: ZooSettings) -> VecEnv:
    """The zoo's number of envs, each ``Monitor(boundary wrapper(gym.make(...)))``, seeded
    ``seed + i`` (as SB3 seeds them), under the zoo's ``VecNormalize``.

    The sub-envs are seeded here, before they are wrapped, not by SB3's ``env.seed``: a
    seeded ``reset`` also reseeds ``RandomTrajectoryLength``, and its lengths must be one
    sequence for all sub-envs, which step K times together."""
    wrap = boundary_wrapper(args)

    def factory(index: int) -> Callable[[], gym.Env]:
        def build() -> gym.Env:
            env = make_base_env(args)
            env.reset(seed=args.seed + index)
            env.action_space.seed(args.seed + index)
            return Monitor(wrap(env))
        return build

    venv: VecEnv = DummyVecEnv([factory(index) for index in range(zoo.n_envs)])
    if zoo.normalize:
        venv = VecNormalize(venv, gamma=zoo.kwargs.get("gamma", 0.99))
    return venv


def learner_kwargs(args: argparse.Namespace, zoo: ZooSettings) -> dict[str, Any]:
    """The zoo's keyword arguments for the method's learner class."""
    kwargs = {key: value for key, value in zoo.kwargs.items() if key != "policy_kwargs"}
    if "policy_kwargs" in zoo.kwargs:
        kwargs["policy_kwargs"] = dict(zoo.kwargs["policy_kwargs"])
    if args.method == "fixed-maxent":
        kwargs["ent_coef"] = kwargs.get("ent_coef", 0.0) + args.ent_bonus
    if args.algo == "ppo":
        # SB3's default, which the zoo keeps (CCEPPO's own default is False).
        kwargs.setdefault("normalize_advantage", True)
        kwargs.pop("n_steps", None)
        if args.plain_sb3:
            kwargs["n_steps"] = args.fixed_length
    else:
        train_freq, gradient_steps = kwargs.pop("train_freq", 1), kwargs.pop("gradient_steps", 1)
        # CCESAC counts gradient steps per env step; the zoo's per train_freq steps.
        per_step = max(1, round(gradient_steps / train_freq)) if gradient_steps > 0 else 1
        if args.plain_sb3:
            kwargs |= {"train_freq": args.fixed_length,
                       "gradient_steps": per_step * args.fixed_length}
        else:
            kwargs["gradient_steps"] = per_step
    return kwargs


def make_model(args: argparse.Namespace, venv: VecEnv, zoo: ZooSettings, log_dir: Path
               ) -> BaseAlgorithm:
    classes = {("ppo", False): CCEPPO, ("ppo", True): PPO, ("sac", False): CCESAC,
               ("sac", True): SAC}
    learner = classes[(args.algo, args.plain_sb3)]
    set_random_seed(args.seed)  # before the networks are built, as SB3's seed= does
    model = learner("MlpPolicy", venv, device="cpu", verbose=0, tensorboard_log=str(log_dir),
                    **learner_kwargs(args, zoo))
    model.action_space.seed(args.seed)
    return model


class EpisodeLog(BaseCallback):
    """Every finished episode of every sub-env, as ``summary.json``'s ``per_episode``; the
    rollouts trained on; and a progress line every ``every`` seconds."""

    def __init__(self, total: int, every: float) -> None:
        super().__init__()
        self.total, self.every = total, every
        self.history: dict[str, list[Any]] = {key: [] for key in EPISODE_KEYS}
        self.rollouts = 0
        self.started = self.last_line = time.time()

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done:
                entry = (float(info["episode"]["r"]), int(info["episode"]["l"]),
                         episode_success(info), int(info[TRAJECTORY_LENGTH]),
                         info.get(POLICY_ENTROPY), int(self.num_timesteps))
                for key, value in zip(EPISODE_KEYS, entry, strict=True):
                    self.history[key].append(value)
        if self.every and time.time() - self.last_line >= self.every:
            self.progress()
        return True

    def _on_rollout_end(self) -> None:
        self.rollouts += 1

    def progress(self) -> None:
        self.last_line = now = time.time()
        returns = self.history["return"][-10:]
        rate = self.num_timesteps / max(now - self.started, 1e-9)
        eta = max(0, self.total - self.num_timesteps) / rate if rate > 0 else math.inf
        mean = f"{np.mean(returns):.3f}" if returns else "n/a"
        lengths = self.history["trajectory_length"]
        print(f"samples {self.num_timesteps}/{self.total} episodes "
              f"{len(self.history['return'])} return(last 10) {mean} K_c "
              f"{lengths[-1] if lengths else 'n/a'} samples/s {rate:.0f} ETA {eta:.0f} s",
              flush=True)


def evaluate(model: BaseAlgorithm, args: argparse.Namespace, venv: VecEnv, episodes: int
             ) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    """The final policy's deterministic actions in ``episodes`` episodes of a fresh env
    (``cce_envs.evaluation.run_episodes``: the ``i``-th reset with seed ``--eval-seed *
    1000 + i``), its observations normalised with the training statistics, frozen:
    ``eval.json``'s metrics, episodes and ``env``, as ``examples/evaluate.py`` writes them
    for any env but the Husky."""
    normalize = venv.normalize_obs if isinstance(venv, VecNormalize) else (lambda obs: obs)

    def policy(observation: Any) -> Any:
        return model.predict(normalize(observation), deterministic=True)[0]

    env = make_base_env(args)
    try:
        outcomes = run_episodes(policy, env, episodes, args.eval_seed)
    finally:
        env.close()
    built = {"max_episode_steps": args.max_episode_steps,
             "env_kwargs": json.loads(args.env_kwargs), "flatten_obs": False,
             "success_key": list(DEFAULT_SUCCESS_KEYS)}
    return (summarize_episodes(outcomes), [outcome.as_json() for outcome in outcomes], built)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    torch.set_num_threads(1)
    run_dir = Path(args.output_dir) / args.run_name
    for path in earlier_run_files(run_dir):  # --overwrite (checked): one run a folder
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
    run_dir.mkdir(parents=True, exist_ok=True)
    zoo = zoo_settings(args.algo, args.env_id)
    venv = make_vec_env(args, zoo)
    model = make_model(args, venv, zoo, run_dir)
    log = EpisodeLog(args.total_timesteps, args.progress_seconds)
    started = time.time()
    model.learn(total_timesteps=args.total_timesteps, callback=log, tb_log_name="tensorboard")
    wall_time = time.time() - started
    if args.progress_seconds:
        log.progress()
    wrapper_counts = venv.get_attr("trajectories_completed", indices=[0])[0]
    trajectory = {"cce": "cce", "random": "random"}.get(args.method, "fixed")
    settings = vars(args) | {"trajectory": trajectory, "n_envs": zoo.n_envs,
                             "normalize": zoo.normalize, "zoo": (args.algo, args.env_id) in ZOO,
                             "learner_kwargs": learner_kwargs(args, zoo),
                             "learner": type(model).__name__}
    summary = build_summary(
        algo=f"sb3-{args.algo}", args=settings, per_episode=log.history,
        samples_used=model.num_timesteps, budget=args.total_timesteps, updates=log.rollouts,
        # the sub-envs' episodes in progress when the budget ran out (SB3 stops mid-episode)
        unfinished_samples=model.num_timesteps - sum(log.history["length"]),
        trajectories=wrapper_counts, wall_time_s=wall_time,
        initial_entropy=getattr(venv.get_attr("schedule", indices=[0])[0],
                                "initial_entropy", None) if args.method == "cce" else None,
        entropy_floor=entropy_floor(venv.action_space) if args.method == "cce" else None)
    write_summary(run_dir, summary)
    if args.eval_episodes:
        evaluation_started = time.time()
        metrics, trials, built = evaluate(model, args, venv, args.eval_episodes)
        write_evaluation(run_dir, env_id=args.env_id,
                         policy=policy_label(f"sb3-{args.algo}", args.run_name),
                         seed=args.eval_seed, terrain_seed=None, metrics=metrics,
                         wall_time_s=time.time() - evaluation_started, episodes=trials,
                         env=built)
        print(f"evaluation: {metrics['episodes']} episodes, mean return "
              f"{metrics['mean_return']:.3f} (std {metrics['std_return']:.3f})"
              + ("" if metrics["success_rate"] is None
                 else f", success rate {metrics['success_rate']:.2f}"), flush=True)
    venv.close()
    print(summary_line(summary), flush=True)
    return summary


if __name__ == "__main__":
    main()
    sys.exit(0)
