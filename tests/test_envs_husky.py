"""Specification of the Husky navigation envs (``cce/HuskyEven-v0``, ``cce/HuskyUneven-v0``)."""

from __future__ import annotations

import doctest
import json
import math
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cce_envs
from cce_envs import husky, plotting, terrain
from cce_envs.husky import HuskyNavigationEnv, distance_reward, elevation_penalty, heading_reward
from cce_envs.terrain import (
    TEST_TERRAIN_SEEDS,
    TRAIN_TERRAIN_SEEDS,
    is_test_terrain_seed,
    uneven_height_map,
)

HUSKY_IDS = ["cce/HuskyEven-v0", "cce/HuskyUneven-v0"]
HELD_OUT = TEST_TERRAIN_SEEDS[0]


@pytest.fixture
def even():
    env = HuskyNavigationEnv(terrain="even")
    yield env
    env.close()


@pytest.fixture
def uneven():
    env = HuskyNavigationEnv(terrain="uneven", terrain_seed=HELD_OUT)
    yield env
    env.close()


def teleport(env: HuskyNavigationEnv, x: float, y: float, z: float, rpy=(0.0, 0.0, 0.0)):
    client = env.bullet_client
    client.resetBasePositionAndOrientation(
        env.robot_id, (x, y, z), client.getQuaternionFromEuler(rpy)
    )
    client.resetBaseVelocity(env.robot_id, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def paper_reward(obs: np.ndarray, beta: float = 1.0, sigma: float = 0.2) -> float:
    """The paper's reward written out independently of the env's code."""
    d, zeta = float(obs[0]), float(obs[1])

    def density(x: float, mean: float) -> float:
        return math.exp(-((x - mean) ** 2) / (2 * sigma**2)) / (sigma * math.sqrt(2 * math.pi))

    reward = beta / 2 * density(d, 0.5) + beta * density(d, 0.0) + (abs(zeta) <= math.pi / 3)
    if len(obs) == 4:
        reward -= abs(float(obs[2])) >= math.pi / 6 or abs(float(obs[3])) >= math.pi / 6
    return reward


# ---------------------------------------------------------------- registration and API


def test_make_without_prior_import_as_in_the_issue():
    code = (
        "import gymnasium as gym, sys; "
        "env = gym.make('cce_envs:cce/HuskyUneven-v0'); obs, info = env.reset(seed=0); "
        "print(obs.shape); env.close()"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(4,)"  # and nothing else: Bullet's C-level chatter is silenced


@pytest.mark.parametrize(
    ("env_id", "steps"),
    [
        ("cce/HuskyEven-v0", 400),
        ("cce/HuskyUneven-v0", 400),
        ("cce/PointMazeMedium-v0", 2000),
        ("cce/PointMazeLarge-v0", 10_000),
    ],
)
def test_registered_with_the_papers_time_limits(env_id, steps):
    assert env_id in cce_envs.ENV_IDS
    assert gym.spec(env_id).max_episode_steps == steps


@pytest.mark.parametrize("env_id", HUSKY_IDS)
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env(env_id, render_mode):
    env = gym.make(env_id, render_mode=render_mode)
    check_env(env.unwrapped)
    env.close()


def test_docstring_examples_run():
    for module in (cce_envs, husky, terrain, plotting):
        result = doctest.testmod(module)
        assert result.failed == 0, module.__name__


def test_spaces_are_float32_boxes_with_physical_bounds():
    env = HuskyNavigationEnv(terrain="uneven", max_linear_velocity=0.8, max_angular_velocity=1.5)
    assert env.action_space.dtype == np.float32
    assert env.action_space.low.tolist() == pytest.approx([-0.8, -1.5])
    assert env.action_space.high.tolist() == pytest.approx([0.8, 1.5])
    space = env.observation_space
    assert space.dtype == np.float32 and space.shape == (4,)
    # d_goal >= 0; signed heading error; roll; pitch.
    assert space.low.tolist() == pytest.approx([0.0, -math.pi, -math.pi, -math.pi / 2])
    assert space.high[1:].tolist() == pytest.approx([math.pi, math.pi, math.pi / 2])
    # d_max: the region's diagonal over the shortest goal distance, 100 sqrt(2) / 10.
    assert space.high[0] == pytest.approx(100 * math.sqrt(2) / 10, rel=1e-6)
    env.close()
    assert HuskyNavigationEnv(terrain="even").observation_space.shape == (2,)


# ---------------------------------------------------------------- reward


def test_reward_functions_at_the_papers_peaks():
    # N(0; 0, 0.2^2) = 1 / (0.2 sqrt(2 pi)) = 1.99471140; N(0.5; 0, 0.2^2) = 1.99471140 e^-3.125.
    peak, tail = 1.9947114020071635, 1.9947114020071635 * math.exp(-3.125)
    assert distance_reward(0.0, beta=1.0, sigma=0.2) == pytest.approx(peak + tail / 2)
    assert distance_reward(0.5, beta=1.0, sigma=0.2) == pytest.approx(peak / 2 + tail)
    assert distance_reward(0.5, beta=3.0, sigma=0.2) == pytest.approx(3 * (peak / 2 + tail))
    assert distance_reward(1.0, beta=1.0, sigma=0.2) < 0.05  # sparse: far from both peaks
    assert heading_reward(math.pi / 3) == 1.0 and heading_reward(-math.pi / 3) == 1.0
    assert heading_reward(math.pi / 3 + 1e-9) == 0.0
    assert (
        elevation_penalty(math.pi / 6, 0.0) == 1.0 and elevation_penalty(0.0, -math.pi / 6) == 1.0
    )
    assert elevation_penalty(0.5, -0.5) == 0.0


@pytest.mark.parametrize(
    ("robot_xy", "goal_xy", "expected"),
    [
        # d = 1, goal ahead: r_head = 1, r_dist = N(1; .5)/2 + N(1; 0) = 0.04383.
        ((0.0, 0.0), (10.0, 0.0), 1.0438321),
        # d = 1, goal behind: only the r_dist tail.
        ((0.0, 0.0), (-10.0, 0.0), 0.0438321),
        # half-way, facing the goal: 1 + N(.5; .5)/2 + N(.5; 0) = 2.0849972.
        ((5.0, 0.0), (10.0, 0.0), 2.0849972),
        # at 1 m of a 10 m goal, d = 0.1: 1 + N(.1; .5)/2 + N(.1; 0) = 1 + 0.1349 + 1.7603.
        ((9.0, 0.0), (10.0, 0.0), 2.8952),
    ],
)
def test_even_reward_at_hand_placed_states(even, robot_xy, goal_xy, expected):
    even.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": goal_xy})
    z = even.robot_pose()[0][2]
    teleport(even, *robot_xy, z)
    obs, reward, *_ = even.step([0.0, 0.0])
    assert reward == pytest.approx(paper_reward(obs), abs=1e-5)
    assert reward == pytest.approx(expected, abs=2e-3)  # the robot settles by a few mm


def test_uneven_reward_is_the_papers_at_every_step_including_the_elevation_term(uneven):
    """A straight-line drive across held-out terrain: every reward equals the formula."""
    penalised = 0
    for seed in range(4):
        obs, _ = uneven.reset(seed=seed, options={"terrain_seed": TEST_TERRAIN_SEEDS[seed]})
        for _ in range(400):
            action = [1.0, float(np.clip(2 * obs[1], -1, 1))]
            obs, reward, terminated, _, _ = uneven.step(action)
            near_threshold = np.isclose(
                np.abs(obs[1:]), [math.pi / 3, math.pi / 6, math.pi / 6], atol=1e-4
            )
            if not near_threshold.any():
                assert reward == pytest.approx(paper_reward(obs), abs=1e-4)
            penalised += abs(obs[2]) >= math.pi / 6 or abs(obs[3]) >= math.pi / 6
            if terminated:
                break
    assert penalised > 0  # the elevation term was exercised


def test_beta_and_sigma_are_used(even):
    env = HuskyNavigationEnv(terrain="even", beta=2.0, sigma=0.3)
    obs, _ = env.reset(seed=0)
    obs, reward, *_ = env.step([0.0, 0.0])
    assert reward == pytest.approx(paper_reward(obs, beta=2.0, sigma=0.3), abs=1e-5)
    env.close()


# ---------------------------------------------------------------- episode end


def test_robot_placed_at_the_goal_succeeds(even):
    even.reset(seed=3)
    gx, gy = even.goal
    teleport(even, gx + 0.5, gy, even.robot_pose()[0][2])
    obs, _, terminated, truncated, info = even.step([0.0, 0.0])
    assert terminated and not truncated
    assert info["navigation"]["success"] is True and info["navigation"]["flipped"] is False
    assert obs[0] < 0.1


def test_straight_line_driver_reaches_a_goal_on_even_ground():
    env = gym.make("cce/HuskyEven-v0")
    obs, info = env.reset(seed=7)
    for _ in range(400):
        obs, _, terminated, truncated, info = env.step([1.0, float(np.clip(2 * obs[1], -1, 1))])
        if terminated or truncated:
            break
    assert terminated and info["navigation"]["success"]
    # 10-15 m at 1 m/s, in far fewer than T = 400 steps of 0.1 s.
    assert 10.0 - 1.0 <= info["navigation"]["path_length"] <= 16.0
    env.close()


def test_upside_down_robot_is_flipped_even_at_the_goal(even):
    even.reset(seed=0)
    gx, gy = even.goal
    teleport(even, gx, gy, 0.5, rpy=(math.pi, 0.0, 0.0))
    _, _, terminated, _, info = even.step([0.0, 0.0])
    assert terminated
    assert info["navigation"]["flipped"] is True
    assert info["navigation"]["success"] is False  # success means reaching it without flipping


def test_robot_sideways_on_a_rock_flank_rolls_over(uneven):
    uneven.reset(seed=0)
    height_map = uneven.height_map
    j, i = np.unravel_index(np.argmax(height_map.slope), height_map.slope.shape)
    x = height_map.extent[0] + i * height_map.spacing
    y = height_map.extent[2] + j * height_map.spacing
    assert math.degrees(height_map.slope[j, i]) > 55
    normal = height_map.normal_at(x, y)
    across_the_slope = math.atan2(normal[1], normal[0]) + math.pi / 2
    uneven.reset(options={"start": (x, y, across_the_slope), "goal": (x + 12.0, y)})
    for _ in range(30):
        _, _, terminated, _, info = uneven.step([0.0, 0.0])
        if terminated:
            break
    assert terminated and info["navigation"]["flipped"] is True


def test_leaving_the_region_ends_the_episode(even):
    even.reset(seed=0, options={"start": (48.0, 0.0, 0.0), "goal": (36.0, 0.0)})
    for _ in range(40):
        _, _, terminated, _, info = even.step([1.0, 0.0])
        if terminated:
            break
    assert terminated and info["navigation"]["out_of_bounds"] is True
    assert info["position"][0] > 49.0


def test_truncated_at_the_papers_horizon_with_metrics():
    env = gym.make("cce/HuskyEven-v0")
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step([0.0, 0.1])
        assert not terminated
        steps += 1
    assert steps == 400
    assert set(info["navigation"]) == {
        "success",
        "flipped",
        "out_of_bounds",
        "path_length",
        "elevation_cost",
    }
    env.close()


# ---------------------------------------------------------------- metrics in info


def test_info_types_and_metric_definitions(uneven):
    _, info = uneven.reset(seed=2)
    positions = [info["position"]]
    for _ in range(120):
        _, _, terminated, _, info = uneven.step([1.0, 0.3 * math.sin(len(positions) / 10)])
        positions.append(info["position"])
        if terminated:
            break
    assert all(type(c) is float for c in info["position"])
    nav = info["navigation"]
    assert {type(v) for k, v in nav.items() if k in ("success", "flipped", "out_of_bounds")} == {
        bool
    }
    xyz = np.array(positions)
    steps = np.diff(xyz, axis=0)
    # Path length: 3-D distance driven between control steps; elevation cost: ||dz||_2.
    assert nav["path_length"] == pytest.approx(np.linalg.norm(steps, axis=1).sum())
    assert nav["elevation_cost"] == pytest.approx(np.linalg.norm(steps[:, 2]))
    assert nav["elevation_cost"] > 0.0


# ---------------------------------------------------------------- actions


@pytest.mark.parametrize(
    ("v", "omega"), [(1.0, 0.0), (0.5, 0.5), (1.0, -1.0), (-0.5, 0.3), (0.3, -0.8)]
)
@pytest.mark.parametrize("heading", [0.0, 1.0, -2.5])
def test_commanded_velocity_is_achieved_within_10_percent_after_1s(even, v, omega, heading):
    even.reset(seed=0, options={"start": (0.0, 0.0, heading)})
    client = even.bullet_client
    speeds, rates = [], []
    for step in range(20):
        even.step([v, omega])
        if step >= 10:  # from t = 1 s to 2 s
            linear, angular = client.getBaseVelocity(even.robot_id)
            _, q = even.robot_pose()
            yaw = client.getEulerFromQuaternion(q)[2]
            speeds.append(linear[0] * math.cos(yaw) + linear[1] * math.sin(yaw))
            rates.append(angular[2])
    assert np.mean(speeds) == pytest.approx(v, rel=0.1, abs=0.02)
    assert np.mean(rates) == pytest.approx(omega, rel=0.1, abs=0.02)


def test_out_of_range_actions_are_clipped_to_the_box():
    clipped, raw = HuskyNavigationEnv(), HuskyNavigationEnv()
    a, _ = clipped.reset(seed=4)
    b, _ = raw.reset(seed=4)
    for _ in range(15):
        a, *_ = clipped.step([1.0, -1.0])
        b, *_ = raw.step(np.array([7.0, -30.0]))
    assert np.array_equal(a, b)
    clipped.close()
    raw.close()


@pytest.mark.parametrize("action", [[np.nan, 0.0], [0.0, np.inf], [1.0], [1.0, 2.0, 3.0], "go"])
def test_bad_actions_raise(even, action):
    even.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        even.step(action)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"terrain": "mars"}, ValueError, "terrain must be one of"),
        ({"goal": "moving"}, ValueError, "goal must be one of"),
        ({"terrain": "even", "terrain_seed": 3}, ValueError, "terrain_seed applies"),
        ({"terrain": "uneven", "terrain_seed": -1}, ValueError, "terrain_seed"),
        ({"goal_distance": (15.0, 10.0)}, ValueError, "goal_distance"),
        ({"goal_distance": 10.0}, TypeError, "goal_distance"),
        ({"max_linear_velocity": 0.0}, ValueError, "max_linear_velocity"),
        ({"sigma": float("nan")}, ValueError, "sigma"),
        ({"flip_threshold": "steep"}, TypeError, "flip_threshold"),
        ({"render_mode": "human"}, ValueError, "render_mode"),
    ],
)
def test_bad_constructor_arguments_raise(kwargs, error, match):
    with pytest.raises(error, match=match):
        HuskyNavigationEnv(**kwargs)


def test_bad_reset_options_raise(even):
    with pytest.raises(ValueError, match="unknown reset options"):
        even.reset(options={"gaol": (1.0, 2.0)})
    with pytest.raises(ValueError, match="terrain='uneven' only"):
        even.reset(options={"terrain_seed": 3})
    with pytest.raises(ValueError, match="start"):
        even.reset(options={"start": (1.0, 2.0)})


# ---------------------------------------------------------------- tasks and terrain


def goal_distance(env: HuskyNavigationEnv) -> float:
    return math.dist(env.start[:2], env.goal)


def test_random_goal_mode_draws_a_new_goal_10_to_15_m_away_each_episode(uneven):
    uneven.reset(seed=0)
    goals = set()
    for _ in range(6):
        uneven.reset()
        goals.add(uneven.goal)
        assert 10.0 <= goal_distance(uneven) <= 15.0
        assert uneven.height_map.max_slope_near(*uneven.goal, 2.0) <= math.radians(15)
    assert len(goals) == 6


def test_fixed_goal_mode_keeps_start_and_goal_until_the_next_seeded_reset():
    env = HuskyNavigationEnv(terrain="uneven", goal="fixed")
    first, _ = env.reset(seed=0)
    task = (env.start, env.goal, env.terrain_seed)
    for _ in range(3):
        obs, _ = env.reset()
        assert (env.start, env.goal, env.terrain_seed) == task
        assert np.array_equal(obs, first)
    env.reset(seed=1)
    assert (env.start, env.goal) != task[:2]
    env.close()


def test_train_and_test_terrain_seeds_are_disjoint():
    assert set(TRAIN_TERRAIN_SEEDS).isdisjoint(TEST_TERRAIN_SEEDS)
    assert not is_test_terrain_seed(TRAIN_TERRAIN_SEEDS[-1]) and is_test_terrain_seed(HELD_OUT)


def test_unpinned_terrain_is_drawn_from_the_training_seeds():
    env = HuskyNavigationEnv(terrain="uneven")
    seeds = set()
    for seed in range(4):
        env.reset(seed=seed)
        seeds.add(env.terrain_seed)
        assert env.terrain_seed in TRAIN_TERRAIN_SEEDS
        env.reset()  # an unseeded reset keeps the terrain
        assert env.terrain_seed in seeds
    assert len(seeds) > 1
    env.reset(options={"terrain_seed": HELD_OUT})  # the evaluation harness' way
    assert env.terrain_seed == HELD_OUT and env.height_map is uneven_height_map(HELD_OUT)
    env.close()


def test_uneven_height_map_is_100_m_square_with_about_4_m_relief():
    height_map = uneven_height_map(HELD_OUT)
    assert height_map.extent == (-50.0, 50.0, -50.0, 50.0)
    assert 3.0 <= np.ptp(height_map.heights) <= 4.0 + 1e-6
    assert not height_map.heights.flags.writeable
    assert uneven_height_map(HELD_OUT) is height_map  # cached per seed
    assert not np.array_equal(uneven_height_map(HELD_OUT + 1).heights, height_map.heights)


def test_height_query_matches_the_physics_surface(uneven):
    uneven.reset(seed=0)
    client = uneven.bullet_client
    rng = np.random.default_rng(0)
    for x, y in rng.uniform(-45, 45, size=(50, 2)):
        hit = client.rayTest((x, y, 50.0), (x, y, -50.0))[0]
        if hit[0] == uneven.robot_id:
            continue
        assert hit[3][2] == pytest.approx(uneven.height_map.height_at(x, y), abs=1e-4)


def test_robot_pose_and_goal_are_exposed(uneven):
    _, info = uneven.reset(seed=5)
    position, orientation = uneven.robot_pose()
    assert position == info["position"] and len(orientation) == 4
    d = math.dist(position[:2], uneven.goal)
    assert d == pytest.approx(math.dist(uneven.start[:2], uneven.goal), abs=0.1)


# ---------------------------------------------------------------- determinism, rendering, leaks


def rollout(env, seed, actions, options=None):
    obs, info = env.reset(seed=seed, options=options)
    observations, positions = [obs], [info["position"]]
    for action in actions:
        obs, _, terminated, truncated, info = env.step(action)
        observations.append(obs)
        positions.append(info["position"])
        if terminated or truncated:
            break
    return np.array(observations), np.array(positions)


@pytest.mark.parametrize("terrain_kind", ["even", "uneven"])
def test_same_seed_and_actions_give_bit_identical_observations(terrain_kind):
    actions = np.random.default_rng(0).uniform(-1, 1, size=(120, 2)).astype(np.float32)
    first, second = (
        HuskyNavigationEnv(terrain=terrain_kind),
        HuskyNavigationEnv(terrain=terrain_kind),
    )
    obs_a, pos_a = rollout(first, 11, actions)
    for seed in range(3):  # give the second env a different history first
        rollout(second, seed, actions[::-1])
    obs_b, pos_b = rollout(second, 11, actions)
    obs_c, _ = rollout(first, 11, actions)
    assert np.array_equal(obs_a, obs_b) and np.array_equal(pos_a, pos_b)
    assert np.array_equal(obs_a, obs_c)
    first.close()
    second.close()


def test_rgb_array_render():
    env = HuskyNavigationEnv(terrain="uneven", terrain_seed=HELD_OUT, render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8
    assert image.std() > 5  # a scene, not a blank frame
    env.close()
    assert HuskyNavigationEnv().render() is None


def test_plot_paths_draws_over_the_height_map(uneven, tmp_path):
    _, info = uneven.reset(seed=0)
    path = [info["position"]]
    for _ in range(30):
        *_, info = uneven.step([1.0, 0.2])
        path.append(info["position"])
    ax = plotting.plot_paths(
        uneven.height_map, [path, path[:10]], goals=[uneven.goal], labels=["a", "b"]
    )
    assert ax.images[0].get_extent() == list(uneven.height_map.extent)
    assert np.allclose(ax.lines[0].get_xydata(), np.array(path)[:, :2])
    ax.figure.savefig(tmp_path / "paths.png")
    assert (tmp_path / "paths.png").stat().st_size > 0
    with pytest.raises(ValueError, match="labels"):
        plotting.plot_paths(uneven.height_map, [path], labels=["a", "b"])


def test_close_disconnects_and_is_idempotent():
    env = HuskyNavigationEnv()
    env.reset(seed=0)
    client_id = env.bullet_client._client
    env.close()
    env.close()
    import pybullet

    assert pybullet.getConnectionInfo(client_id)["isConnected"] == 0
    with pytest.raises(RuntimeError, match="closed"):
        env.step([0.0, 0.0])


LEAK_CHECK = """
import json, os, pybullet
from cce_envs.husky import HuskyNavigationEnv
from pybullet_utils.bullet_client import BulletClient

def rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

def cycle(k):
    env = HuskyNavigationEnv(terrain="even")
    env.reset(seed=k)
    env.step([1.0, 0.5])
    env.close()

for k in range(20):  # warm-up: imports, caches, allocator pools
    cycle(k)
probe = BulletClient(pybullet.DIRECT); first_free_id = probe._client; probe.disconnect()
before = rss_mb()
for k in range(200):
    cycle(k)
after = rss_mb()
probe = BulletClient(pybullet.DIRECT); free_id = probe._client; probe.disconnect()
print(json.dumps({"growth_mb": after - before, "first_free_id": first_free_id, "free_id": free_id}))
"""


@pytest.mark.slow
def test_200_create_close_cycles_leak_no_clients_or_memory():
    # A child process with a fixed malloc mmap threshold: glibc's adaptive threshold otherwise
    # makes RSS jump once by tens of MB at an arbitrary cycle, which is not a leak.
    env = {**os.environ, "MALLOC_MMAP_THRESHOLD_": "131072"}
    out = subprocess.run(
        [sys.executable, "-c", LEAK_CHECK], capture_output=True, text=True, check=True, env=env
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["free_id"] == result["first_free_id"]  # every client was disconnected
    # PyBullet 3.2.7 itself keeps ~8 kB per URDF load (one per env); a leaked world or
    # terrain would cost >= 100 kB per cycle, 20 MB over 200.
    assert result["growth_mb"] < 5.0
