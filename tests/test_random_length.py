"""RandomTrajectoryLength: MAC's geometric law (K = 2**J, J ~ Geometric(1/2) capped at
floor(log2 T_max)) and the uniform [k0, alpha] law, seeded, with boundaries at the drawn
lengths, on the code path of the fixed baseline."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import SyncVectorEnv
from gymnasium.wrappers import TimeLimit
from hypothesis import given, settings
from hypothesis import strategies as st

from cce_wrappers import (
    POLICY_ENTROPY,
    TRAJECTORY_BOUNDARY,
    TRAJECTORY_LENGTH,
    RandomTrajectoryLength,
    VectorRandomTrajectoryLength,
)
from tests.scheduled_env import ScheduledEpisodeEnv
from tests.test_wrappers import algorithm_1_boundaries

DRAWS = 10_000


def drawn_lengths(env: gym.Env, draws: int) -> list[int]:
    """The lengths of ``draws`` trajectories, read at their boundaries (spanning mode: every
    trajectory runs to its K)."""
    lengths = []
    env.reset(seed=0)
    while len(lengths) < draws:
        info = env.step(env.action_space.sample())[4]
        if info[TRAJECTORY_BOUNDARY]:
            lengths.append(info[TRAJECTORY_LENGTH])
    return lengths


def five_sigma_bounds(probabilities: dict[int, float], n: int) -> dict[int, tuple[float, float]]:
    """Per outcome, the count's binomial mean +- 5 standard deviations: a fixed seed passes
    them for the right law (a 5-sigma excursion has probability about 6e-7 per outcome)."""
    return {value: (n * p - 5 * math.sqrt(n * p * (1 - p)), n * p + 5 * math.sqrt(n * p * (1 - p)))
            for value, p in probabilities.items()}


def capped_geometric(max_level: int) -> dict[int, float]:
    """P(K = 2**j) for J ~ Geometric(1/2) on {1, 2, ...}, J = min(J, max_level)."""
    law = {2 ** j: 2.0 ** -j for j in range(1, max_level)}
    law[2 ** max_level] = 2.0 ** -(max_level - 1)
    return law


def test_geometric_lengths_follow_macs_law_on_10000_draws():
    env = RandomTrajectoryLength(
        TimeLimit(ScheduledEpisodeEnv(), 300), max_episode_steps=300, seed=1,
        boundary_at_episode_end=False)  # T_max = T = 300: J_max = floor(log2 300) = 8
    lengths = drawn_lengths(env, DRAWS)
    law = capped_geometric(8)
    assert set(lengths) <= set(law)
    counts = {k: lengths.count(k) for k in law}
    bounds = five_sigma_bounds(law, DRAWS)
    for k, (low, high) in bounds.items():
        assert low <= counts[k] <= high, (k, counts[k], low, high)
    # The same bounds reject the laws one would get wrong: J from 0 (K = 1 allowed), J with
    # p = 1/3, a cap of 2**7 (log2 rounded the other way), and K uniform over the powers of
    # two. (No cap at all gives K > 256, which the first assertion catches. Redrawing above
    # the cap instead of capping halves P(K = 256) only, 39 against 78 expected draws: within
    # 5 sigma at 10,000 draws, so no test of this size can tell those two readings apart.)
    wrong_laws = {
        "J from 0": {2 ** j: 2.0 ** -(j + 1) for j in range(0, 8)},
        "p = 1/3": {2 ** j: (2 / 3) ** (j - 1) / 3 for j in range(1, 9)},
        "cap 2**7": capped_geometric(7),
        "uniform over powers": {2 ** j: 1 / 8 for j in range(1, 9)},
    }
    for name, wrong in wrong_laws.items():
        assert any(not low <= DRAWS * wrong.get(k, 0.0) <= high
                   for k, (low, high) in bounds.items()), name


def test_max_length_sets_t_max_and_a_power_of_two_is_its_own_cap():
    env = RandomTrajectoryLength(TimeLimit(ScheduledEpisodeEnv(), 1000), max_length=16,
                                 max_episode_steps=1000, seed=0, boundary_at_episode_end=False)
    lengths = drawn_lengths(env, 2000)
    assert set(lengths) == {2, 4, 8, 16}  # floor(log2 16) = 4, reached
    assert lengths.count(16) == pytest.approx(2000 / 8, abs=5 * math.sqrt(2000 / 8))


def test_uniform_lengths_cover_k0_to_alpha_inclusive_and_nothing_else():
    env = RandomTrajectoryLength(TimeLimit(ScheduledEpisodeEnv(), 100), "uniform", k0=3,
                                 alpha=7, max_episode_steps=100, seed=2,
                                 boundary_at_episode_end=False)
    lengths = drawn_lengths(env, DRAWS)
    assert set(lengths) == {3, 4, 5, 6, 7}
    for k, (low, high) in five_sigma_bounds(dict.fromkeys(range(3, 8), 0.2), DRAWS).items():
        assert low <= lengths.count(k) <= high


def test_uniform_defaults_to_cces_range_from_t():
    env = RandomTrajectoryLength(gym.make("Pendulum-v1"), "uniform", seed=0)  # T = 200
    env.reset(seed=0)
    drawn = [env.reset()[1][TRAJECTORY_LENGTH] for _ in range(5000)]  # one draw per episode
    assert min(drawn) == 20 and max(drawn) == 400  # schedule_for_horizon(200)


@pytest.mark.parametrize("distribution", ["geometric", "uniform"])
def test_algorithm_1_boundaries_come_at_each_episodes_drawn_length(distribution):
    episode_lengths = [37, 5, 60, 1, 22, 48, 13, 60]
    env = RandomTrajectoryLength(TimeLimit(ScheduledEpisodeEnv(episode_lengths), 60),
                                 distribution, seed=3, max_episode_steps=60,
                                 **({"k0": 2, "alpha": 30} if distribution == "uniform" else {}))
    env.reset(seed=0)
    drawn, flagged = [], []
    for episode in range(len(episode_lengths)):
        if episode:
            env.reset()
        episode_flags, lengths, done, t = [], set(), False, 0
        while not done:
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            t += 1
            done = terminated or truncated
            lengths.add(info[TRAJECTORY_LENGTH])
            if info[TRAJECTORY_BOUNDARY]:
                episode_flags.append(t)
        assert len(lengths) == 1  # one draw per episode, as CCE chooses one K per episode
        drawn.append(lengths.pop())
        flagged.append(episode_flags)
    assert flagged == algorithm_1_boundaries(drawn, episode_lengths, [True] * len(drawn))
    assert len(set(drawn)) > 1


def spanning_lengths(episode_lengths: list[int | None], seed: int, steps: int) -> list[int]:
    """Spanning mode, the env reset as soon as an episode ends (as SB3's vector envs reset a
    sub-env): the length of each trajectory that ended within ``steps`` steps."""
    env = RandomTrajectoryLength(TimeLimit(ScheduledEpisodeEnv(episode_lengths), 1000),
                                 max_episode_steps=1000, seed=seed,
                                 boundary_at_episode_end=False)
    env.reset(seed=0)
    lengths = []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        if info[TRAJECTORY_BOUNDARY]:
            lengths.append(info[TRAJECTORY_LENGTH])
        if terminated or truncated:
            env.reset()
    return lengths


@settings(max_examples=60, deadline=None)
@given(episode_lengths=st.lists(st.integers(1, 40), min_size=1, max_size=6),
       seed=st.integers(0, 2**32 - 1))
def test_spanning_draws_one_length_per_trajectory_wherever_the_episodes_end(
        episode_lengths, seed):
    """The lengths of the same seed are one sequence whether episodes end inside a trajectory,
    on its boundary (a reset just after the boundary draws nothing more) or never: so
    the sub-envs of a vector env, seeded alike and stepped together, keep the same K although
    their episodes end at different steps."""
    endless = spanning_lengths([None], seed, 400)
    ending = spanning_lengths(episode_lengths, seed, 400)
    assert ending == endless


def test_sub_envs_stepped_together_flag_the_same_steps_whatever_their_episodes():
    """SB3's vector envs wrap every sub-env in its own wrapper with the same ``seed=``: their
    boundaries must come at the same steps, or the learner's rollout has no single K."""
    schedules = [[2], [4, 3], [8, 1, 7], [16], [None], [5, 11], [2, 2, 4], [32, 6]]
    envs = [RandomTrajectoryLength(TimeLimit(ScheduledEpisodeEnv(lengths), 1000),
                                   max_episode_steps=1000, seed=7,
                                   boundary_at_episode_end=False) for lengths in schedules]
    for env in envs:
        env.reset(seed=0)
    boundaries = 0
    for _ in range(2000):
        flags = []
        for env in envs:
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            flags.append(info[TRAJECTORY_BOUNDARY])
            if terminated or truncated:
                env.reset()
        assert len(set(flags)) == 1, flags
        boundaries += flags[0]
    assert boundaries > 100


def test_reset_with_a_seed_makes_the_lengths_deterministic_and_reports_do_not_draw():
    def lengths(reset_seed: int, seed: int | None = None, report: bool = False) -> list[int]:
        env = RandomTrajectoryLength(TimeLimit(ScheduledEpisodeEnv(), 400), seed=seed,
                                     max_episode_steps=400, boundary_at_episode_end=False)
        env.reset(seed=reset_seed)
        drawn = []
        for _ in range(500):
            info = env.step(env.action_space.sample())[4]
            if report:  # the learner's reports are logged, never draw
                assert env.report_entropy(1.0) == env.next_trajectory_length
            if info[TRAJECTORY_BOUNDARY]:
                drawn.append(info[TRAJECTORY_LENGTH])
        return drawn

    assert lengths(0) == lengths(0) == lengths(0, report=True) != lengths(1)
    assert lengths(0, seed=5) == lengths(0, seed=5) != lengths(0, seed=6)
    unseeded = RandomTrajectoryLength(gym.make("Pendulum-v1"), seed=9)
    other = RandomTrajectoryLength(gym.make("Pendulum-v1"), seed=9)
    assert unseeded.reset()[1] == other.reset()[1]  # seed= alone seeds them too


@pytest.mark.filterwarnings("ignore::cce_wrappers.AbandonedTrajectoryWarning")  # resets early
def test_entropy_reports_are_validated_and_logged_like_the_fixed_baseline():
    env = RandomTrajectoryLength(gym.make("Pendulum-v1"), seed=0)
    env.reset(seed=0)
    k = env.trajectory_length
    assert env.report_entropy(1.25) == k  # before the first step: this trajectory's K
    info = env.step(env.action_space.sample())[4]
    assert (info[TRAJECTORY_LENGTH], info[POLICY_ENTROPY]) == (k, 1.25)
    with pytest.raises(ValueError, match=r"entropy must be a finite real number, got inf"):
        env.report_entropy(float("inf"))
    env.set_entropy_probe(lambda observations: np.full(len(observations), 0.5))
    assert env.reset()[1][POLICY_ENTROPY] == 0.5


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("distribution", ["geometric", "uniform"])
@pytest.mark.parametrize("boundary_at_episode_end", [True, False])
def test_check_env_passes(distribution, boundary_at_episode_end):
    for env_id in ("Pendulum-v1", "CartPole-v1"):
        env = RandomTrajectoryLength(gym.make(env_id).unwrapped, distribution,
                                     max_episode_steps=64, seed=0,
                                     boundary_at_episode_end=boundary_at_episode_end,
                                     **({"k0": 1, "alpha": 3} if distribution == "uniform"
                                        else {}))
        check_env(env, skip_render_check=True)


def test_spec_records_the_law_and_seed_and_rebuilds_it():
    env = RandomTrajectoryLength(gym.make("Pendulum-v1"), "uniform", k0=4, alpha=9, seed=7,
                                 boundary_at_episode_end=False)
    kwargs = env.spec.additional_wrappers[-1].kwargs
    assert (kwargs["distribution"], kwargs["k0"], kwargs["alpha"], kwargs["seed"]) == (
        "uniform", 4, 9, 7)
    assert kwargs["boundary_at_episode_end"] is False
    rebuilt = gym.make(gym.envs.registration.EnvSpec.from_json(env.spec.to_json()))
    assert isinstance(rebuilt, RandomTrajectoryLength)
    first = [env.reset(seed=s)[1][TRAJECTORY_LENGTH] for s in range(5)]
    assert first == [rebuilt.reset(seed=s)[1][TRAJECTORY_LENGTH] for s in range(5)]


def test_bad_arguments_say_what_is_allowed():
    env = gym.make("Pendulum-v1")
    with pytest.raises(ValueError, match=r"distribution must be 'geometric' \(MAC's K = 2\*\*J\)"):
        RandomTrajectoryLength(env, "poisson")
    with pytest.raises(ValueError, match=r"max_length \(T_max\) must be >= 2"):
        RandomTrajectoryLength(env, max_length=1)
    with pytest.raises(ValueError, match=r"k0 and alpha bound the 'uniform' distribution"):
        RandomTrajectoryLength(env, alpha=30)
    with pytest.raises(ValueError, match=r"max_length caps the 'geometric' distribution"):
        RandomTrajectoryLength(env, "uniform", max_length=30)
    with pytest.raises(ValueError, match=r"alpha must be >= k0, got k0=9 > alpha=4"):
        RandomTrajectoryLength(env, "uniform", k0=9, alpha=4)
    with pytest.raises(ValueError, match=r"capped at T_max.*pass max_length="):
        RandomTrajectoryLength(ScheduledEpisodeEnv())
    with pytest.raises(TypeError, match=r"seed must be an integer or None, got 1.5"):
        RandomTrajectoryLength(env, seed=1.5)


def test_the_vector_form_draws_one_length_per_rollout_from_the_same_law():
    envs = VectorRandomTrajectoryLength(
        SyncVectorEnv([lambda: TimeLimit(ScheduledEpisodeEnv([7, None]), 50)] * 2),
        max_length=32, max_episode_steps=50, seed=4)
    lengths = drawn_lengths(envs, 3000)
    law = capped_geometric(5)
    assert set(lengths) == set(law)
    for k, (low, high) in five_sigma_bounds(law, 3000).items():
        assert low <= lengths.count(k) <= high
    assert envs.samples_used == 2 * sum(lengths) - (envs.episodes_started - 2)
