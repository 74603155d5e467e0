"""Clearpath Husky goal navigation on even or uneven terrain (PyBullet), as in the CCE paper.

The robot starts at a random pose and must drive to a goal 10-15 m away. Actions are body
velocities ``(v, omega)``; observations and rewards are the paper's (see
:class:`HuskyNavigationEnv`). The uneven terrain is a seeded procedural height map
(:mod:`cce_envs.terrain`) with rocks steep enough to flip a robot that drives over them.

Example:
    >>> import gymnasium as gym
    >>> env = gym.make("cce_envs:cce/HuskyUneven-v0", terrain_seed=10_000)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, float(obs[0])
    ((4,), 1.0)
    >>> obs, reward, terminated, truncated, info = env.step([1.0, 0.0])
    >>> sorted(info["navigation"])
    ['elevation_cost', 'flipped', 'out_of_bounds', 'path_length', 'success']
    >>> env.close()
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Iterator
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pybullet_data
from gymnasium import spaces

from cce_envs import HUSKY_T
from cce_envs.terrain import (
    TERRAIN_SIZE,
    TRAIN_TERRAIN_SEEDS,
    HeightMap,
    flat_height_map,
    uneven_height_map,
)


@contextlib.contextmanager
def silenced_c_output(stderr: bool = False) -> Iterator[None]:
    """Send the C-level stdout (and optionally stderr) to /dev/null while the block runs.

    Bullet prints its URDF warnings and connection banners with ``printf``, which Python's
    ``sys.stdout`` redirection cannot catch; only the file descriptor can be swapped.
    """
    fds = [1, 2] if stderr else [1]
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = [os.dup(fd) for fd in fds]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
    finally:
        for fd, copy in zip(fds, saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


with silenced_c_output(stderr=True):  # pybullet prints its build time on import
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

__all__ = ["HuskyNavigationEnv", "TimeLimitHorizon"]

HUSKY_URDF = os.path.join(pybullet_data.getDataPath(), "husky", "husky.urdf")
WHEEL_JOINTS = ("front_left_wheel", "rear_left_wheel", "front_right_wheel", "rear_right_wheel")
WHEEL_RADIUS = 0.17775  # m, from the URDF
TRACK_WIDTH = 0.5708  # m, between left and right wheel centres
# Skid steering: the wheels slip sideways when turning, so the robot turns as if its track
# were wider. 1.2 is the measured open-loop factor; the velocity tracker below removes the
# remaining error.
EFFECTIVE_TRACK_FACTOR = 1.2
WHEEL_TORQUE_LIMIT = 100.0  # N m per wheel; traction, not torque, limits the robot
# Bullet's friction anisotropy along (rolling, lateral, normal): lower lateral friction lets
# the skid-steer turn smoothly instead of juddering (measured; docs/environments.md).
WHEEL_ANISOTROPIC_FRICTION = (1.0, 0.5, 1.0)
# Rubber on dirt. At Bullet's default 0.5 the robot cannot climb onto rocks: a straight-line
# driver then got stuck in 32 % of episodes and flipped in 3 % (33 % flips at 1.0).
GROUND_FRICTION = 1.0

PHYSICS_TIMESTEP = 1.0 / 60.0
SUBSTEPS = 6
CONTROL_PERIOD = PHYSICS_TIMESTEP * SUBSTEPS  # 0.1 s, the paper's control step
SETTLE_SUBSTEPS = 12  # at reset: let the robot settle on its wheels before the first obs
SPAWN_CLEARANCE = 0.03  # m between wheels and ground when the robot is dropped at reset
# The velocity tracker integrates the error between commanded and measured (v, omega) and
# adds it to the wheel command; open loop, omega drifts by +-12 % with heading (Bullet's
# friction directions) and v drops by 10 % in tight turns.
TRACKING_GAIN = 0.5
TRACKING_AUTHORITY = 0.5  # the correction is at most this fraction of the velocity limit

TERRAIN_HALF_DIAGONAL = TERRAIN_SIZE / math.sqrt(2.0)
REGION_MARGIN = 1.0  # m: leaving the region (less this margin) ends the episode
START_HALF_WIDTH = 25.0  # m: starts are drawn in the central 50 m x 50 m square
GOAL_EDGE_MARGIN = 5.0  # m: goals keep this far from the edge of the region
SPAWN_MAX_SLOPE = math.radians(15.0)  # starts and goals avoid rocks and steep ground
SPAWN_CLEAR_RADIUS = 2.0  # m around a start or goal that must be gentle

TERRAINS = ("even", "uneven")
GOAL_MODES = ("random", "fixed")
RESET_OPTIONS = ("terrain_seed", "start", "goal")
REWARDS = ("paper", "arrival")
PAPER_HORIZON = HUSKY_T  # the paper's T, the registered time limit (cce_envs.HUSKY_T)

_SQRT_2PI = math.sqrt(2.0 * math.pi)


def gaussian_density(x: float, mean: float, sigma: float) -> float:
    """The normal density N(x; mean, sigma^2), normaliser included."""
    z = (x - mean) / sigma
    return math.exp(-0.5 * z * z) / (sigma * _SQRT_2PI)


def distance_reward(d_goal: float, beta: float, sigma: float) -> float:
    """The paper's r_dist: ``beta/2 N(d; 0.5, sigma^2) + beta N(d; 0, sigma^2)``.

    Two narrow peaks in the normalised goal distance: half-way (0.5) and at the goal (0).
    """
    return 0.5 * beta * gaussian_density(d_goal, 0.5, sigma) + beta * gaussian_density(
        d_goal, 0.0, sigma
    )


def max_distance_reward(beta: float, sigma: float) -> float:
    """The largest value of :func:`distance_reward` over ``d_goal >= 0``.

    Beyond 0.5 both densities fall, so the maximum lies in ``[0, 0.5]``: found on a grid of
    step 0.001 there, then refined by golden-section search around the best grid point. With
    the paper's values it is at ``d_goal`` = 0.0125, a hair above ``r_dist(0)``, since the
    half-way peak's tail rises towards 0.5 faster than the goal peak falls.

    Example:
        >>> round(max_distance_reward(1.0, 0.2), 6), round(distance_reward(0.0, 1.0, 0.2), 6)
        (2.041951, 2.038532)
    """
    grid = np.linspace(0.0, 0.5, 501)
    values = [distance_reward(float(d), beta, sigma) for d in grid]
    best = int(np.argmax(values))
    low, high = float(grid[max(best - 1, 0)]), float(grid[min(best + 1, len(grid) - 1)])
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):  # the bracket shrinks to 0.002 * 0.618^60, below float resolution
        a, b = high - ratio * (high - low), low + ratio * (high - low)
        if distance_reward(a, beta, sigma) >= distance_reward(b, beta, sigma):
            high = b
        else:
            low = a
    return max(max(values), distance_reward(0.5 * (low + high), beta, sigma))


def heading_reward(zeta_goal: float) -> float:
    """The paper's r_head: 1 when the goal is within 60 degrees of the heading, else 0."""
    return 1.0 if abs(zeta_goal) <= math.pi / 3 else 0.0


def elevation_penalty(roll: float, pitch: float) -> float:
    """The paper's r_elev: 1 when roll or pitch reaches 30 degrees, else 0."""
    return 1.0 if abs(roll) >= math.pi / 6 or abs(pitch) >= math.pi / 6 else 0.0


def _check_number(name: str, value: Any, low: float = 0.0, strict: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise TypeError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < low or (strict and value == low):
        bound = f"> {low}" if strict else f">= {low}"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")
    return value


def _check_terrain_seed(value: Any, name: str = "terrain_seed") -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ValueError(f"{name} must be a non-negative int or None, got {value!r}")
    return int(value)


def _check_point(name: str, value: Any, size: int) -> tuple[float, ...]:
    try:
        point = tuple(float(c) for c in value)
    except (TypeError, ValueError):
        raise TypeError(
            f"options[{name!r}] must be a sequence of {size} numbers, got {value!r}"
        ) from None
    if len(point) != size or not all(math.isfinite(c) for c in point):
        raise ValueError(f"options[{name!r}] must be {size} finite numbers, got {value!r}")
    return point


class HuskyNavigationEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""Drive a Clearpath Husky to a goal 10-15 m away, on even or uneven terrain.

    - **Action** ``(v, omega)``: forward speed (m/s) and yaw rate (rad/s), a float32 Box
      bounded by ``max_linear_velocity`` and ``max_angular_velocity``; out-of-range actions are
      clipped, non-finite ones raise ``ValueError``. Each is held for one 0.1 s control step.
    - **Observation** (float32): ``[d_goal, zeta_goal]``, plus ``[roll, pitch]`` on uneven
      terrain: the goal distance over the distance at reset, and the *signed* angle from the
      heading to the goal in ``[-pi, pi]`` (the paper's is unsigned: a stated deviation).
    - **Reward**: the paper's ``r_dist + r_head`` (``- r_elev`` on uneven terrain) by default;
      ``reward="arrival"`` adds the arrival bonus ``(horizon - t) * r_max`` at the step that
      reaches the goal (:attr:`goal_reward` is ``r_max``; ``info["arrival_bonus"]`` holds it),
      so that arriving pays. The bonus counts to the time limit ``gym.make`` applies
      (:class:`TimeLimitHorizon`); a ``horizon`` that disagrees with it raises.
    - **Episode end**: terminated on success (within ``goal_radius``), flip-over (tilt past
      ``flip_threshold``) or leaving the 100 m x 100 m region; truncated by the time limit.
    - **Info**: ``"is_success"`` (bool), ``"navigation"`` (the paper's test metrics so far:
      ``success``, ``flipped``, ``out_of_bounds``, ``path_length``, ``elevation_cost``) and
      ``"position"`` (the chassis' ``(x, y, z)``).
    - **Tasks**: ``goal="random"`` draws a new start and goal at every reset; ``goal="fixed"``
      keeps them until the next seeded reset. Reset options (unknown keys raise):
      ``terrain_seed`` (uneven only), ``start`` ``(x, y, yaw)``, ``goal`` ``(x, y)``.
    - **Attributes** on ``env.unwrapped``: :attr:`height_map`, :attr:`terrain_seed`,
      :attr:`goal`, :attr:`start`, :meth:`robot_pose`, :attr:`bullet_client`,
      :attr:`robot_id`.

    The rewards' formulas, why the arrival variant exists and what it was measured to do,
    the physics settings and the test-terrain protocol: docs/environments.md.

    Args:
        terrain: ``"even"`` (flat ground) or ``"uneven"`` (seeded procedural terrain).
        terrain_seed: the uneven map's seed; ``None`` draws from the training seeds.
        goal: ``"random"`` (a new start and goal each episode) or ``"fixed"``.
        goal_distance: ``(low, high)`` range of start-to-goal distances in metres.
        max_linear_velocity: speed limit in m/s (the Husky's top speed is 1.0 m/s).
        max_angular_velocity: yaw-rate limit in rad/s.
        goal_radius: success distance in metres (about the robot's length).
        flip_threshold: tilt of the chassis from vertical, in radians, beyond which the robot
            counts as flipped (1.309 rad = 75 deg, past the static tipping angle).
        beta: amplitude of ``r_dist``.
        sigma: standard deviation of the two ``r_dist`` peaks (the paper's 0.2).
        reward: ``"paper"`` (default, exactly the paper's) or ``"arrival"`` (adds the arrival
            bonus).
        horizon: the ``T`` the arrival bonus counts the remaining steps to (``"arrival"``
            only); ``None`` (default): the time limit of ``gym.make``, else the paper's 400.
            Given, it must equal the time limit.
        render_mode: ``None`` or ``"rgb_array"`` (320x240 chase view, PyBullet's software
            renderer).

    Example:
        >>> env = HuskyNavigationEnv(terrain="even")
        >>> obs, info = env.reset(seed=1)
        >>> env.observation_space.shape, env.action_space.high.tolist()
        ((2,), [1.0, 1.0])
        >>> 10.0 <= float(np.hypot(*(np.subtract(env.goal, env.start[:2])))) <= 15.0
        True
        >>> env.close()
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": round(1.0 / CONTROL_PERIOD),
    }
    render_width = 320
    render_height = 240

    def __init__(
        self,
        terrain: str = "even",
        terrain_seed: int | None = None,
        goal: str = "random",
        goal_distance: tuple[float, float] = (10.0, 15.0),
        max_linear_velocity: float = 1.0,
        max_angular_velocity: float = 1.0,
        goal_radius: float = 1.0,
        flip_threshold: float = 1.309,
        beta: float = 1.0,
        sigma: float = 0.2,
        render_mode: str | None = None,
        *,
        reward: str = "paper",
        horizon: int | None = None,
    ) -> None:
        if terrain not in TERRAINS:
            raise ValueError(f"terrain must be one of {TERRAINS}, got {terrain!r}")
        if goal not in GOAL_MODES:
            raise ValueError(f"goal must be one of {GOAL_MODES}, got {goal!r}")
        if terrain_seed is not None:
            if terrain == "even":
                raise ValueError(
                    f"terrain_seed applies to terrain='uneven' only, got {terrain_seed!r} "
                    "with terrain='even'"
                )
            terrain_seed = _check_terrain_seed(terrain_seed)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        try:
            low, high = (float(x) for x in goal_distance)
        except (TypeError, ValueError):
            raise TypeError(
                f"goal_distance must be a (low, high) pair, got {goal_distance!r}"
            ) from None
        if not (0.0 < low <= high <= TERRAIN_HALF_DIAGONAL) or not math.isfinite(high):
            raise ValueError(
                f"goal_distance must satisfy 0 < low <= high <= {TERRAIN_HALF_DIAGONAL:.0f} m, "
                f"got {goal_distance!r}"
            )
        self.terrain = terrain
        self._uneven = terrain == "uneven"
        self.goal_mode = goal
        self.goal_distance = (low, high)
        self.max_linear_velocity = _check_number("max_linear_velocity", max_linear_velocity)
        self.max_angular_velocity = _check_number("max_angular_velocity", max_angular_velocity)
        self.goal_radius = _check_number("goal_radius", goal_radius)
        self.flip_threshold = _check_number("flip_threshold", flip_threshold)
        if self.flip_threshold > math.pi:
            raise ValueError(f"flip_threshold must be at most pi, got {flip_threshold!r}")
        self.beta = _check_number("beta", beta, strict=False)
        self.sigma = _check_number("sigma", sigma)
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
        if horizon is not None and (isinstance(horizon, bool)
                                    or not isinstance(horizon, int | np.integer) or horizon < 1):
            raise ValueError(f"horizon must be an int >= 1 (the time limit T), got {horizon!r}")
        self.reward_mode = reward
        self._arrival = reward == "arrival"
        # Whether the caller chose the horizon: then a different time limit is a mistake to
        # refuse, not a value to adopt (see bind_time_limit).
        self._horizon_given = horizon is not None
        #: ``T``, the step the arrival bonus counts to (see the class docstring).
        self.horizon = PAPER_HORIZON if horizon is None else int(horizon)
        #: ``r_max``: the per-step reward on the goal, facing it, level (the reward's maximum).
        self.goal_reward = max_distance_reward(self.beta, self.sigma) + heading_reward(0.0)
        self._steps = 0
        self.render_mode = render_mode
        self._pinned_terrain_seed = terrain_seed
        self._drawn_terrain_seed: int | None = None

        v_max, w_max = self.max_linear_velocity, self.max_angular_velocity
        self.action_space = spaces.Box(
            low=np.array([-v_max, -w_max], dtype=np.float32),
            high=np.array([v_max, w_max], dtype=np.float32),
            dtype=np.float32,
        )
        self.d_max = float(np.float32(2.0 * TERRAIN_HALF_DIAGONAL / low))
        obs_high = [self.d_max, math.pi] + ([math.pi, math.pi / 2] if terrain == "uneven" else [])
        obs_low = [0.0, -math.pi] + ([-math.pi, -math.pi / 2] if terrain == "uneven" else [])
        self.observation_space = spaces.Box(
            low=np.array(obs_low, dtype=np.float32),
            high=np.array(obs_high, dtype=np.float32),
            dtype=np.float32,
        )
        self._cos_flip = math.cos(self.flip_threshold)
        self._half_track = 0.5 * EFFECTIVE_TRACK_FACTOR * TRACK_WIDTH

        with silenced_c_output():
            self._client: BulletClient | None = BulletClient(connection_mode=pybullet.DIRECT)
        self._built_terrain_seed: int | str | None = "none built"
        self.height_map: HeightMap = flat_height_map()
        self.terrain_seed: int | None = terrain_seed
        self.robot_id = -1
        self.wheel_joints: tuple[int, ...] = ()
        self._goal_marker = -1
        self.start: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.goal: tuple[float, float] = (0.0, 0.0)
        self._task_drawn = False

    # ------------------------------------------------------------------ public helpers
    @property
    def bullet_client(self) -> BulletClient:
        """This env's private PyBullet client (DIRECT mode)."""
        if self._client is None:
            raise RuntimeError("the environment is closed")
        return self._client

    def bind_time_limit(self, max_episode_steps: int) -> None:
        """Count the arrival bonus to the time limit this env runs under.

        Called by :class:`TimeLimitHorizon` when ``gym.make`` builds the env. Raises
        ``ValueError`` if a ``horizon`` was passed and differs: the bonus would be paid for
        steps the episode cannot have (or the episode would outlive the horizon).
        """
        limit = int(max_episode_steps)
        if self._horizon_given and self.horizon != limit:
            raise ValueError(
                f"horizon={self.horizon} disagrees with the time limit "
                f"max_episode_steps={limit}: the arrival bonus counts the steps left to the "
                "time limit; leave horizon unset (it follows max_episode_steps) or pass the "
                "same value"
            )
        self.horizon = limit

    def robot_pose(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """Chassis centre of mass ``(x, y, z)`` in m and orientation quaternion ``(x, y, z, w)``."""
        return self.bullet_client.getBasePositionAndOrientation(self.robot_id)

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(
                f"unknown reset options {sorted(unknown)}; allowed: {list(RESET_OPTIONS)}"
            )
        new_world = seed is not None or not self._task_drawn
        self._select_terrain(options.get("terrain_seed"), new_world)
        if new_world or self.goal_mode == "random" or "terrain_seed" in options:
            self.start, self.goal = self._draw_task()
            self._task_drawn = True
        if "start" in options:
            self.start = _check_point("start", options["start"], 3)  # type: ignore[assignment]
        if "goal" in options:
            self.goal = _check_point("goal", options["goal"], 2)  # type: ignore[assignment]
        self._build_world()
        self._spawn_robot()

        (x, y, z), quat = self._get_pose(self.robot_id)
        self._initial_distance = max(math.hypot(self.goal[0] - x, self.goal[1] - y), 1e-6)
        self._last_position = (x, y, z)
        self._last_heading = self.heading(quat)
        self._measured = (0.0, 0.0)
        self._correction = [0.0, 0.0]
        self._path_length = 0.0
        self._elevation_sq = 0.0
        self._steps = 0
        obs, _, _, flipped = self._observe(x, y, quat, self._last_heading)
        return obs, self._info(x, y, z, success=False, flipped=flipped, out_of_bounds=False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        v_cmd, w_cmd = self._clip_action(action)
        client = self._client
        if client is None:
            raise RuntimeError("step() called on a closed environment")

        # Integral velocity correction, bounded so a stuck robot cannot wind it up.
        v_meas, w_meas = self._measured
        corr = self._correction
        v_lim = TRACKING_AUTHORITY * self.max_linear_velocity
        w_lim = TRACKING_AUTHORITY * self.max_angular_velocity
        corr[0] = min(v_lim, max(-v_lim, corr[0] + TRACKING_GAIN * (v_cmd - v_meas)))
        corr[1] = min(w_lim, max(-w_lim, corr[1] + TRACKING_GAIN * (w_cmd - w_meas)))
        v_wheel = v_cmd + corr[0]
        w_wheel = (w_cmd + corr[1]) * self._half_track
        left = (v_wheel - w_wheel) / WHEEL_RADIUS
        right = (v_wheel + w_wheel) / WHEEL_RADIUS
        self._set_motors(
            self.robot_id,
            self.wheel_joints,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=(left, left, right, right),
            forces=self._wheel_forces,
        )
        for _ in range(SUBSTEPS):
            self._step_simulation()

        (x, y, z), quat = self._get_pose(self.robot_id)
        x0, y0, z0 = self._last_position
        dx, dy, dz = x - x0, y - y0, z - z0
        self._path_length += math.sqrt(dx * dx + dy * dy + dz * dz)
        self._elevation_sq += dz * dz
        qx, qy, qz, qw = quat
        heading = self.heading(quat)
        # Measured body velocities over the step: displacement along the chassis' x axis,
        # and change of heading.
        v_meas = (
            dx * (1.0 - 2.0 * (qy * qy + qz * qz))
            + dy * 2.0 * (qx * qy + qw * qz)
            + dz * 2.0 * (qx * qz - qw * qy)
        ) / CONTROL_PERIOD
        w_meas = math.remainder(heading - self._last_heading, math.tau) / CONTROL_PERIOD
        self._measured = (v_meas, w_meas)
        self._last_position = (x, y, z)
        self._last_heading = heading

        obs, reward, distance, flipped = self._observe(x, y, quat, heading)
        out_of_bounds = not self.height_map.contains(x, y, REGION_MARGIN)
        success = distance <= self.goal_radius and not flipped
        terminated = success or flipped or out_of_bounds
        info = self._info(x, y, z, success, flipped, out_of_bounds)
        self._steps += 1
        if self._arrival:
            if self._steps > self.horizon:
                raise RuntimeError(
                    f"step {self._steps} of an episode with horizon={self.horizon}: "
                    "reward='arrival' counts its bonus in steps left to the horizon, so the "
                    "horizon must equal the time limit: use gym.make(id, max_episode_steps=n) "
                    "(the env then counts to n), or pass horizon=n to an env constructed "
                    "directly and wrap it in TimeLimit(env, n)"
                )
            bonus = (self.horizon - self._steps) * self.goal_reward if success else 0.0
            reward += bonus
            info["arrival_bonus"] = bonus
        return obs, reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        """A 320x240 RGB chase view (``render_mode="rgb_array"``), else ``None``."""
        if self.render_mode != "rgb_array":
            return None
        client = self.bullet_client
        (x, y, z), quat = self._get_pose(self.robot_id)
        view = client.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=(x, y, z),
            distance=7.0,
            yaw=math.degrees(self.heading(quat)) - 90.0,
            pitch=-35.0,
            roll=0.0,
            upAxisIndex=2,
        )
        projection = client.computeProjectionMatrixFOV(
            fov=60.0, aspect=self.render_width / self.render_height, nearVal=0.1, farVal=100.0
        )
        _, _, rgba, _, _ = client.getCameraImage(
            self.render_width,
            self.render_height,
            viewMatrix=view,
            projectionMatrix=projection,
            renderer=pybullet.ER_TINY_RENDERER,
            shadow=0,
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(self.render_height, self.render_width, 4)
        return np.ascontiguousarray(image[:, :, :3])

    def close(self) -> None:
        if self._client is not None:
            with contextlib.suppress(pybullet.error):
                self._client.disconnect()
            self._client = None
        super().close()

    # ------------------------------------------------------------------ internals
    def _clip_action(self, action: Any) -> tuple[float, float]:
        try:
            v, w = action  # unpacking, not np.asarray: 2 us less per step
            v, w = float(v), float(w)
        except (TypeError, ValueError):
            raise ValueError(
                f"action must be 2 numbers (v in m/s, omega in rad/s), got {action!r}"
            ) from None
        if not (math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f"action must be finite, got {action!r}")
        v_max, w_max = self.max_linear_velocity, self.max_angular_velocity
        return min(v_max, max(-v_max, v)), min(w_max, max(-w_max, w))

    @staticmethod
    def heading(quat: tuple[float, float, float, float]) -> float:
        """Yaw (radians, counter-clockwise from +x) of a chassis orientation ``(x, y, z, w)``."""
        qx, qy, qz, qw = quat
        return math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))

    def _observe(
        self, x: float, y: float, quat: tuple[float, float, float, float], heading: float
    ) -> tuple[np.ndarray, float, float, bool]:
        """Observation, reward, distance to the goal and flip flag at the given pose."""
        qx, qy, qz, qw = quat
        gx, gy = self.goal
        distance = math.hypot(gx - x, gy - y)
        d_goal = min(distance / self._initial_distance, self.d_max)
        zeta = math.remainder(math.atan2(gy - y, gx - x) - heading, math.tau)
        reward = distance_reward(d_goal, self.beta, self.sigma) + heading_reward(zeta)
        # cos(tilt) is the vertical component of the chassis' up axis.
        flipped = 1.0 - 2.0 * (qx * qx + qy * qy) < self._cos_flip
        if self._uneven:
            roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
            pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
            reward -= elevation_penalty(roll, pitch)
            obs = np.array((d_goal, zeta, roll, pitch), dtype=np.float32)
        else:
            obs = np.array((d_goal, zeta), dtype=np.float32)
        return obs, reward, distance, flipped

    def _info(
        self, x: float, y: float, z: float, success: bool, flipped: bool, out_of_bounds: bool
    ) -> dict[str, Any]:
        return {
            "is_success": bool(success),  # the key cce_wrappers.episode_success reads
            "position": (x, y, z),
            "navigation": {
                "success": bool(success),
                "flipped": bool(flipped),
                "out_of_bounds": bool(out_of_bounds),
                "path_length": self._path_length,
                "elevation_cost": math.sqrt(self._elevation_sq),
            },
        }

    def _select_terrain(self, option_seed: Any, new_world: bool) -> None:
        if self.terrain == "even":
            if option_seed is not None:
                raise ValueError(
                    f"options['terrain_seed'] applies to terrain='uneven' only, got {option_seed!r}"
                )
            self.terrain_seed, self.height_map = None, flat_height_map()
            return
        if self._pinned_terrain_seed is None and (new_world or self._drawn_terrain_seed is None):
            index = int(self.np_random.integers(len(TRAIN_TERRAIN_SEEDS)))
            self._drawn_terrain_seed = TRAIN_TERRAIN_SEEDS[index]
        if option_seed is not None:
            self.terrain_seed = _check_terrain_seed(option_seed, "options['terrain_seed']")
        elif self._pinned_terrain_seed is not None:
            self.terrain_seed = self._pinned_terrain_seed
        else:
            self.terrain_seed = self._drawn_terrain_seed
        self.height_map = uneven_height_map(self.terrain_seed)

    def _draw_task(self) -> tuple[tuple[float, float, float], tuple[float, float]]:
        """A start pose and goal away from steep ground, from ``np_random``."""
        rng, hmap = self.np_random, self.height_map
        low, high = self.goal_distance

        def gentle(x: float, y: float) -> bool:
            return hmap.is_flat or hmap.max_slope_near(x, y, SPAWN_CLEAR_RADIUS) <= SPAWN_MAX_SLOPE

        for _ in range(10_000):
            sx, sy = rng.uniform(-START_HALF_WIDTH, START_HALF_WIDTH, size=2)
            if not gentle(sx, sy):
                continue
            for _ in range(100):
                direction, distance = rng.uniform(-math.pi, math.pi), rng.uniform(low, high)
                gx, gy = sx + distance * math.cos(direction), sy + distance * math.sin(direction)
                if hmap.contains(gx, gy, GOAL_EDGE_MARGIN) and gentle(gx, gy):
                    yaw = rng.uniform(-math.pi, math.pi)
                    return (float(sx), float(sy), float(yaw)), (float(gx), float(gy))
        raise RuntimeError(f"no gentle start and goal found on terrain {self.terrain_seed}")

    def _build_world(self) -> None:
        """Create terrain and robot when the terrain changed, and snapshot the fresh world."""
        if self._built_terrain_seed == self.terrain_seed:
            return
        client, hmap = self.bullet_client, self.height_map
        client.resetSimulation()
        client.setGravity(0.0, 0.0, -9.81)
        # No cone friction: with it a commanded omega is tracked at only ~0.3x.
        client.setPhysicsEngineParameter(
            fixedTimeStep=PHYSICS_TIMESTEP, numSubSteps=0, enableConeFriction=0
        )
        flags = pybullet.URDF_MERGE_FIXED_LINKS | pybullet.URDF_USE_IMPLICIT_CYLINDER
        flags |= (
            pybullet.URDF_ENABLE_CACHED_GRAPHICS_SHAPES
            if self.render_mode is not None
            else pybullet.URDF_IGNORE_VISUAL_SHAPES  # visuals cost 10 ms a load
        )
        with silenced_c_output():
            if hmap.is_flat:
                shape = client.createCollisionShape(pybullet.GEOM_PLANE)
                offset = 0.0
            else:
                n_y, n_x = hmap.heights.shape
                shape = client.createCollisionShape(
                    pybullet.GEOM_HEIGHTFIELD,
                    meshScale=(hmap.spacing, hmap.spacing, 1.0),
                    heightfieldData=hmap.heights.ravel(),
                    numHeightfieldRows=n_x,  # Bullet's "rows" run along x
                    numHeightfieldColumns=n_y,
                )
                # Bullet centres the heightfield vertically on (min + max) / 2.
                offset = 0.5 * (float(hmap.heights.min()) + float(hmap.heights.max()))
            terrain_id = client.createMultiBody(0, shape, basePosition=(0.0, 0.0, offset))
            # Loaded high above the terrain, so that the snapshot holds no contacts.
            self.robot_id = client.loadURDF(HUSKY_URDF, (0.0, 0.0, 100.0), flags=flags)
        client.changeDynamics(terrain_id, -1, lateralFriction=GROUND_FRICTION)
        joints = {
            client.getJointInfo(self.robot_id, j)[1].decode(): j
            for j in range(client.getNumJoints(self.robot_id))
        }
        self.wheel_joints = tuple(joints[name] for name in WHEEL_JOINTS)
        self._wheel_forces = (WHEEL_TORQUE_LIMIT,) * len(self.wheel_joints)
        for joint in self.wheel_joints:
            client.changeDynamics(
                self.robot_id, joint, anisotropicFriction=WHEEL_ANISOTROPIC_FRICTION
            )
        # The chassis pose Bullet reports and sets is that of its centre of mass.
        self._inertial_offset = client.getDynamicsInfo(self.robot_id, -1)[3:5]
        if self.render_mode is not None:
            client.changeVisualShape(terrain_id, -1, rgbaColor=(0.55, 0.6, 0.4, 1.0))
            marker = client.createVisualShape(
                pybullet.GEOM_SPHERE, radius=0.4, rgbaColor=(1.0, 0.1, 0.1, 0.9)
            )
            self._goal_marker = client.createMultiBody(0, -1, marker)
        # Restoring this snapshot at each reset is bit-exact (it restores contact caches too)
        # and, unlike reloading the URDF, leaks no memory in PyBullet 3.2.7 (8 kB a load).
        self._fresh_world = client.saveState()
        self._built_terrain_seed = self.terrain_seed
        self._step_simulation = client.stepSimulation
        self._set_motors = client.setJointMotorControlArray
        self._get_pose = client.getBasePositionAndOrientation

    def _spawn_robot(self) -> None:
        """Put the Husky at :attr:`start`, standing on the local surface normal, and settle it."""
        client, hmap = self.bullet_client, self.height_map
        client.restoreState(self._fresh_world)
        sx, sy, yaw = self.start
        up = hmap.normal_at(sx, sy)
        forward = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        forward -= forward.dot(up) * up
        forward /= np.linalg.norm(forward)
        rotation = np.column_stack([forward, np.cross(up, forward), up])
        footprint = np.array([sx, sy, float(hmap.height_at(sx, sy))]) + SPAWN_CLEARANCE * up
        position, orientation = client.multiplyTransforms(
            footprint.tolist(), _matrix_to_quaternion(rotation), *self._inertial_offset
        )
        client.resetBasePositionAndOrientation(self.robot_id, position, orientation)
        client.setJointMotorControlArray(
            self.robot_id,
            self.wheel_joints,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=(0.0,) * len(self.wheel_joints),
            forces=self._wheel_forces,
        )
        for _ in range(SETTLE_SUBSTEPS):
            client.stepSimulation()
        if self._goal_marker >= 0:
            gx, gy = self.goal
            client.resetBasePositionAndOrientation(
                self._goal_marker, (gx, gy, float(hmap.height_at(gx, gy)) + 0.4), (0, 0, 0, 1)
            )


class TimeLimitHorizon(gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                       gym.utils.RecordConstructorArgs):
    """Tell a :class:`HuskyNavigationEnv` the time limit it runs under; otherwise a no-op.

    Gymnasium builds the env before its ``TimeLimit`` and gives the env itself a spec with
    ``max_episode_steps=None``, so the env cannot see ``gym.make(id, max_episode_steps=n)``;
    the arrival bonus, which counts the steps left to T, then counted to 400 whatever ``n``
    was. The Husky ids list this wrapper in their spec's ``additional_wrappers``, which
    ``gym.make`` applies right outside the ``TimeLimit`` (and again on ``gym.make(env.spec)``):
    it reads the limit from ``env.spec.max_episode_steps`` and passes it to
    :meth:`HuskyNavigationEnv.bind_time_limit`. Without a time limit
    (``max_episode_steps=-1``) it changes nothing.
    """

    def __init__(self, env: gym.Env[np.ndarray, np.ndarray]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        limit = env.spec.max_episode_steps if env.spec is not None else None
        husky = env.unwrapped
        if limit is not None and isinstance(husky, HuskyNavigationEnv):
            try:
                husky.bind_time_limit(limit)
            except ValueError:
                env.close()  # gym.make returns nothing to close: free the Bullet client
                raise


def _matrix_to_quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion ``(x, y, z, w)`` of a proper rotation matrix (Shepperd's method)."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s)
    return tuple(float(c) for c in q)
