"""Test-time evaluation on held-out terrain: the paper's SR, PL and EC.

The paper tests each policy on 100 trials with goals 10 m away, in environments different
from training. :func:`evaluation_trials` fixes those trials from a seed: on uneven terrain every
trial gets its own terrain from :data:`~cce_envs.terrain.TEST_TERRAIN_SEEDS` (never used in
training), and a start and goal drawn on it; consecutive evaluation seeds use disjoint
terrains (:func:`held_out_terrain_seed`), so 10 seeds x 100 trials meet 1000 different terrains
and confidence intervals over seeds include the variation across terrains. Every method
evaluated with the same seed meets the same trials, so their results pair up.

Any other env is evaluated by :func:`run_episodes`: return, length and success (where the env
reports it) of seeded episodes, summarised by :func:`summarize_episodes`. Both kinds seed
episode ``i`` of evaluation seed ``s`` with :func:`trial_seed` (``s * 1000 + i``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from cce_envs.terrain import TEST_TERRAIN_SEEDS, is_test_terrain_seed
from cce_wrappers import episode_success

__all__ = [
    "EpisodeOutcome", "EpisodeResult", "evaluate", "evaluation_trials", "held_out_terrain_seed",
    "policy_space_mismatch", "run_episodes", "space_mismatch", "summarize",
    "summarize_episodes", "trial_seed",
]

#: The paper's test trials: "the goal 10 meters away".
TEST_GOAL_DISTANCE = (10.0, 10.0)
#: The Husky ids; the reward variant does not change what is measured at test time.
HUSKY_IDS = (
    "cce/HuskyEven-v0", "cce/HuskyUneven-v0", "cce/HuskyEvenArrival-v0", "cce/HuskyUnevenArrival-v0"
)
UNEVEN_IDS = ("cce/HuskyUneven-v0", "cce/HuskyUnevenArrival-v0")

Policy = Callable[[np.ndarray], Any]


@dataclass
class EpisodeResult:
    """One test trial."""

    success: bool
    flipped: bool
    out_of_bounds: bool
    path_length: float
    elevation_cost: float
    steps: int
    terrain_seed: int | None
    start: list[float]
    goal: list[float]
    path: list[list[float]] | None  # (x, y, z) per step, for the first few trials


def held_out_terrain_seed(seed: int, trial: int, trials: int) -> int:
    """The held-out terrain of trial ``trial`` of ``trials`` under evaluation seed ``seed``.

    Terrain number ``(seed * trials + trial) mod 1000`` of :data:`TEST_TERRAIN_SEEDS`: the
    trials of one seed are consecutive terrains and the next seed starts where this one
    ended, so 10 consecutive seeds x 100 trials (the grid's ``10000 + s``, ``s = 0..9``) use
    all 1000 test terrains exactly once, and any ``1000 // trials`` consecutive seeds use
    disjoint sets. Beyond 1000 trials in all the numbering wraps around and terrains repeat
    (each still once per 1000 consecutive (seed, trial) pairs). Deterministic: no RNG.

    Example:
        >>> held_out_terrain_seed(10_000, 0, 100), held_out_terrain_seed(10_001, 0, 100)
        (10000, 10100)
        >>> held_out_terrain_seed(10_009, 99, 100), held_out_terrain_seed(10_010, 0, 100)
        (10999, 10000)
    """
    if not 0 <= trial < trials:
        raise ValueError(f"trial must be in [0, trials={trials}), got {trial}")
    return TEST_TERRAIN_SEEDS[(seed * trials + trial) % len(TEST_TERRAIN_SEEDS)]


def evaluation_trials(env_id: str, episodes: int, seed: int, terrain_seed: int | None = None
               ) -> list[dict[str, Any]]:
    """The reset arguments of each trial: a seed, and on uneven terrain a test terrain
    (:func:`held_out_terrain_seed`, one per (seed, trial); ``terrain_seed`` pins one for every
    trial)."""
    if env_id not in HUSKY_IDS:
        raise ValueError(f"evaluation runs on {HUSKY_IDS}, got {env_id!r}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    uneven = env_id in UNEVEN_IDS
    if terrain_seed is not None and not uneven:
        raise ValueError(f"terrain_seed applies to {' or '.join(UNEVEN_IDS)} only, got "
                         f"{terrain_seed!r} with {env_id}")
    if terrain_seed is not None and not is_test_terrain_seed(terrain_seed):
        raise ValueError(f"terrain_seed {terrain_seed!r} is not a held-out test terrain: use one "
                         f"of TEST_TERRAIN_SEEDS ({TEST_TERRAIN_SEEDS.start}.."
                         f"{TEST_TERRAIN_SEEDS.stop - 1})")
    tasks = []
    for episode in range(episodes):
        terrain = terrain_seed if terrain_seed is not None else held_out_terrain_seed(
            seed, episode, episodes)
        options = {"terrain_seed": terrain} if uneven else {}
        tasks.append({"seed": trial_seed(seed, episode), "options": options})
    return tasks


def trial_seed(seed: int, episode: int) -> int:
    """The reset seed of episode ``episode`` under evaluation seed ``seed``: ``seed * 1000 +
    episode``, for the Husky's trials and any other env's episodes alike (the first 1000
    episodes of consecutive evaluation seeds never share a reset seed).

    >>> trial_seed(10_000, 0), trial_seed(10_000, 99)
    (10000000, 10000099)
    """
    return seed * 1000 + episode


def space_mismatch(env_id: str, observation_shape: tuple[int, ...],
                   action_shape: tuple[int, ...]) -> str | None:
    """How a policy's observation and action shapes differ from ``env_id``'s spaces (the env
    is made, not reset), or None when they fit: a policy trained on another env fails here,
    before any trial, and not at the first step."""
    env = gym.make(env_id)
    try:
        expected = (env.observation_space.shape, env.action_space.shape)
    finally:
        env.close()
    if (tuple(observation_shape), tuple(action_shape)) == expected:
        return None
    return (f"the policy takes observations of shape {tuple(observation_shape)} and gives "
            f"actions of shape {tuple(action_shape)}, but {env_id} has observations of shape "
            f"{expected[0]} and actions of shape {expected[1]}: it was trained on another env")


def evaluate(
    make_policy: Callable[[gym.Env], Policy],
    env_id: str,
    episodes: int = 100,
    seed: int = 10_000,
    record_paths: int = 3,
    progress: Callable[[int], None] | None = None,
    terrain_seed: int | None = None,
) -> list[EpisodeResult]:
    """Run the test trials of ``(env_id, episodes, seed)`` with the policy.

    Args:
        make_policy: given the env, returns ``observation -> action`` (a loaded policy
            ignores the env; a planner reads ``env.unwrapped``).
        env_id: a Husky id.
        episodes: number of trials (the paper's 100).
        seed: selects the trials; the same seed gives the same trials to every method.
        record_paths: trials whose per-step positions are kept, for path figures.
        progress: called with the trial index after each trial.
        terrain_seed: run every trial on this terrain (uneven only).
    """
    env = gym.make(env_id, goal_distance=TEST_GOAL_DISTANCE)
    try:
        policy = make_policy(env)
        results = []
        for index, task in enumerate(evaluation_trials(env_id, episodes, seed, terrain_seed)):
            observation, info = env.reset(**task)
            unwrapped = env.unwrapped
            path = [list(info["position"])] if index < record_paths else None
            steps, done = 0, False
            while not done:
                observation, _, terminated, truncated, info = env.step(policy(observation))
                steps += 1
                done = terminated or truncated
                if path is not None:
                    path.append(list(info["position"]))
            navigation = info["navigation"]
            results.append(EpisodeResult(
                success=bool(navigation["success"]), flipped=bool(navigation["flipped"]),
                out_of_bounds=bool(navigation["out_of_bounds"]),
                path_length=float(navigation["path_length"]),
                elevation_cost=float(navigation["elevation_cost"]), steps=steps,
                terrain_seed=unwrapped.terrain_seed, start=list(unwrapped.start),
                goal=list(unwrapped.goal), path=path))
            if progress is not None:
                progress(index)
        return results
    finally:
        env.close()


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def summarize(results: list[EpisodeResult]) -> dict[str, Any]:
    """SR, PL (over successful trials, ``None`` if none), EC (over all trials), flip rate."""
    successes = [r for r in results if r.success]
    return {
        "episodes": len(results),
        "success_rate": len(successes) / len(results),
        "path_length": _mean([r.path_length for r in successes]),
        "elevation_cost": _mean([r.elevation_cost for r in results]),
        "elevation_cost_successful": _mean([r.elevation_cost for r in successes]),
        "flip_rate": sum(r.flipped for r in results) / len(results),
        "out_of_bounds_rate": sum(r.out_of_bounds for r in results) / len(results),
        "mean_steps": float(np.mean([r.steps for r in results])),
    }


def as_json(results: list[EpisodeResult]) -> list[dict[str, Any]]:
    """The trials as JSON-ready dicts; recorded path points rounded to 1 mm (they are
    drawn, not measured from, and grids commit one file per run)."""
    records = [asdict(r) for r in results]
    for record in records:
        if record.get("path"):
            record["path"] = [[round(float(c), 3) for c in point] for point in record["path"]]
    return records


def markdown_table(label: str, summary: dict[str, Any]) -> str:
    def show(value: float | None, scale: float = 1.0, decimals: int = 2) -> str:
        return "n/a" if value is None or math.isnan(value) else f"{scale * value:.{decimals}f}"

    return "\n".join([
        "| policy | trials | SR % | PL m (successful) | EC | flip % |",
        "|---|---|---|---|---|---|",
        f"| {label} | {summary['episodes']} | {show(summary['success_rate'], 100, 0)} | "
        f"{show(summary['path_length'])} | {show(summary['elevation_cost'], 1, 3)} | "
        f"{show(summary['flip_rate'], 100, 0)} |",
    ])


# -- any other env: return, length and success of seeded episodes -----------------------------
@dataclass
class EpisodeOutcome:
    """One evaluation episode of any env."""

    seed: int  # what the env was reset with (:func:`trial_seed`)
    episode_return: float  # the sum of its rewards
    length: int
    success: bool | None  # the last step's info (None: the env reported no success)
    terminated: bool
    truncated: bool

    def as_json(self) -> dict[str, Any]:
        """As ``eval.json`` lists it (``return``, as ``summary.json`` names it)."""
        record = asdict(self)
        return {"seed": record.pop("seed"), "return": record.pop("episode_return"), **record}


def policy_space_mismatch(policy: Any, env: gym.Env) -> str | None:
    """How a loaded policy (:class:`cce_deploy.Policy`) does not fit ``env``'s spaces, or
    None when it does: the observation shape, and a Box policy's bounds or a Discrete
    policy's actions. Checked before any episode, so that a policy of another env (or of an
    env whose observations the run flattened) fails at once and not at the first step."""
    observations = env.observation_space
    if observations.shape != tuple(policy.observation_shape):
        if observations.shape is None or isinstance(observations, gym.spaces.Dict):
            return (f"the env's observations are {observations}, which the policy cannot "
                    f"take (it takes arrays of shape {tuple(policy.observation_shape)}): the "
                    "run flattened them (flatten_obs), or was trained on another env")
        return (f"the policy takes observations of shape {tuple(policy.observation_shape)} "
                f"but the env gives {observations.shape}: it was trained on another env")
    actions = env.action_space
    if isinstance(actions, gym.spaces.Discrete) and policy.discrete:
        first, last = int(actions.start), int(actions.start + actions.n - 1)
        if [first, last] == [int(policy.action_low[0]), int(policy.action_high[0])]:
            return None
        return (f"the policy chooses actions {int(policy.action_low[0])} to "
                f"{int(policy.action_high[0])} but the env's are {actions}")
    if isinstance(actions, gym.spaces.Box) and not policy.discrete:
        if (actions.shape == policy.action_low.shape
                and np.array_equal(actions.low.astype(np.float32), policy.action_low)
                and np.array_equal(actions.high.astype(np.float32), policy.action_high)):
            return None
        return (f"the policy acts in the box [{policy.action_low.tolist()}, "
                f"{policy.action_high.tolist()}] but the env's actions are {actions}")
    kind = "a Discrete" if policy.discrete else "a Box"
    return f"the policy acts in {kind} space but the env's actions are {actions}"


def run_episodes(
    policy: Policy,
    env: gym.Env,
    episodes: int,
    seed: int,
    success_key: str | tuple[str, ...] | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[EpisodeOutcome]:
    """Run ``episodes`` episodes of ``policy`` in ``env``, episode ``i`` reset with
    :func:`trial_seed` ``(seed, i)``, each to its end (termination or the env's step limit).

    ``success_key``: the info keys of success, read at each episode's last step
    (:func:`cce_wrappers.episode_success`; default ``is_success``, then ``success``).
    ``progress`` is called with the episode index after each episode.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    outcomes = []
    for index in range(episodes):
        observation, info = env.reset(seed=trial_seed(seed, index))
        total, steps, terminated, truncated = 0.0, 0, False, False
        while not (terminated or truncated):
            observation, reward, terminated, truncated, info = env.step(policy(observation))
            total += float(reward)
            steps += 1
        outcomes.append(EpisodeOutcome(
            seed=trial_seed(seed, index), episode_return=total, length=steps,
            success=episode_success(info, success_key), terminated=bool(terminated),
            truncated=bool(truncated)))
        if progress is not None:
            progress(index)
    return outcomes


def summarize_episodes(outcomes: list[EpisodeOutcome]) -> dict[str, Any]:
    """``eval.json``'s metrics of any env but the Husky: the episodes' return (mean, std,
    min, max), mean length, success rate over the episodes that reported success (``None``
    if none did) and how many did, and the shares that terminated and were truncated.

    >>> summarize_episodes([EpisodeOutcome(0, 1.0, 10, True, True, False),
    ...                     EpisodeOutcome(1, 3.0, 20, None, False, True)])["success_rate"]
    1.0
    """
    returns = [outcome.episode_return for outcome in outcomes]
    reported = [outcome.success for outcome in outcomes if outcome.success is not None]
    return {
        "episodes": len(outcomes),
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "min_return": float(np.min(returns)),
        "max_return": float(np.max(returns)),
        "mean_length": float(np.mean([outcome.length for outcome in outcomes])),
        "success_rate": _mean([float(success) for success in reported]),
        "success_reported": len(reported),
        "terminated_rate": sum(outcome.terminated for outcome in outcomes) / len(outcomes),
        "truncated_rate": sum(outcome.truncated for outcome in outcomes) / len(outcomes),
    }


def episodes_table(label: str, summary: dict[str, Any]) -> str:
    """The printed table of :func:`summarize_episodes`."""
    success = ("n/a (not reported)" if summary["success_rate"] is None
               else f"{100 * summary['success_rate']:.0f}")
    return "\n".join([
        "| policy | episodes | return (mean ± std) | min / max return | length (mean) | "
        "success % |",
        "|---|---|---|---|---|---|",
        f"| {label} | {summary['episodes']} | {summary['mean_return']:.2f} ± "
        f"{summary['std_return']:.2f} | {summary['min_return']:.2f} / "
        f"{summary['max_return']:.2f} | {summary['mean_length']:.1f} | {success} |",
    ])
