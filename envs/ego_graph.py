"""Ego-graph: a classical, elevation-aware local planner for the Husky (the paper's baseline).

At every control step the planner lays out a graph of constant-``(v, omega)`` arcs from the
robot's current pose over a short horizon, scores each arc by the terrain it would cross
(elevation gradient along the arc and the steepest slope under it) plus its progress to the
goal, and executes the first action of the best arc. It reads the terrain from the env's
height map: privileged access that the learned policies do not have.

Example:
    >>> import gymnasium as gym
    >>> from cce_envs.ego_graph import EgoGraphPlanner
    >>> env = gym.make("cce_envs:cce/HuskyUneven-v0", terrain_seed=10_000)
    >>> planner = EgoGraphPlanner(env.unwrapped)
    >>> obs, info = env.reset(seed=0)
    >>> action = planner(obs)
    >>> action.shape, bool(env.action_space.contains(action))
    ((2,), True)
    >>> env.close()
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cce_envs.husky import HuskyNavigationEnv

__all__ = ["EgoGraphParameters", "EgoGraphPlanner"]


@dataclass(frozen=True)
class EgoGraphParameters:
    """The planner's knobs (defaults used for every result in ``docs/results.md``).

    Attributes:
        linear_speeds: forward speeds of the arcs, as fractions of the env's speed limit.
        angular_rates: number of yaw rates, spread evenly over the env's yaw-rate limit
            (odd, so that straight ahead is one of them).
        horizon: seconds each arc is rolled out for.
        samples: points per arc at which the terrain is read.
        progress_weight: cost per metre of distance to the goal left at the arc's end,
            relative to the distance now (negative for progress).
        gradient_weight: cost per unit of mean absolute elevation gradient |dz/ds| along
            the arc.
        slope_weight: cost per radian of the steepest terrain slope under the arc beyond
            ``safe_slope``.
        safe_slope: slope (radians) that costs nothing; the Husky tips at about 0.6 rad of
            side slope.
        heading_weight: cost per radian of heading error to the goal at the arc's end, so
            that near the goal the robot turns towards it instead of circling.
    """

    linear_speeds: tuple[float, ...] = (0.4, 1.0)
    angular_rates: int = 11
    horizon: float = 3.0
    samples: int = 15
    progress_weight: float = 1.0
    gradient_weight: float = 6.0
    slope_weight: float = 20.0
    safe_slope: float = 0.25
    heading_weight: float = 0.3


class EgoGraphPlanner:
    """A callable ``observation -> (v, omega)`` that plans on the env's height map.

    Args:
        env: the unwrapped :class:`~cce_envs.husky.HuskyNavigationEnv` it drives (it reads
            ``robot_pose()``, ``goal`` and ``height_map`` at every call).
        parameters: see :class:`EgoGraphParameters`.
    """

    def __init__(self, env: HuskyNavigationEnv, parameters: EgoGraphParameters | None = None
                 ) -> None:
        if not isinstance(env, HuskyNavigationEnv):
            raise TypeError(f"EgoGraphPlanner drives a HuskyNavigationEnv (pass env.unwrapped), "
                            f"got {type(env).__name__}")
        self.env = env
        self.parameters = parameters or EgoGraphParameters()
        p = self.parameters
        if p.angular_rates < 1 or p.angular_rates % 2 == 0:
            raise ValueError(f"angular_rates must be odd and >= 1, got {p.angular_rates}")
        if p.samples < 2 or p.horizon <= 0:
            raise ValueError(f"samples must be >= 2 and horizon > 0, got {p.samples}, "
                             f"{p.horizon}")
        speeds = np.asarray(p.linear_speeds, dtype=float) * env.max_linear_velocity
        rates = np.linspace(-1.0, 1.0, p.angular_rates) * env.max_angular_velocity
        v, w = np.meshgrid(speeds, rates, indexing="ij")
        self.arcs = np.stack([v.ravel(), w.ravel()], axis=1)  # (n_arcs, 2): v, omega
        self._times = np.linspace(p.horizon / p.samples, p.horizon, p.samples)

    def rollout(self, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc points ``(n_arcs, samples)`` for x and y, and the headings at the arc ends."""
        v, w = self.arcs[:, :1], self.arcs[:, 1:]
        t = self._times[None, :]
        heading = yaw + w * t
        straight = np.abs(w) < 1e-9
        safe_w = np.where(straight, 1.0, w)
        # Unicycle kinematics in closed form; straight arcs separately (omega -> 0 limit).
        xs = np.where(straight, x + v * t * math.cos(yaw),
                      x + v / safe_w * (np.sin(heading) - math.sin(yaw)))
        ys = np.where(straight, y + v * t * math.sin(yaw),
                      y - v / safe_w * (np.cos(heading) - math.cos(yaw)))
        return xs, ys, heading[:, -1]

    def arc_costs(self, x: float, y: float, yaw: float) -> np.ndarray:
        """The cost of every arc from the pose ``(x, y, yaw)``."""
        p, height_map = self.parameters, self.env.height_map
        gx, gy = self.env.goal
        xs, ys, end_heading = self.rollout(x, y, yaw)
        distance_now = math.hypot(gx - x, gy - y)
        # Progress: the closest the arc comes to the goal (it may pass it before its end).
        distances = np.hypot(gx - xs, gy - ys)
        cost = p.progress_weight * (distances.min(axis=1) - distance_now)
        end_bearing = np.arctan2(gy - ys[:, -1], gx - xs[:, -1])
        heading_error = np.abs(np.remainder(end_bearing - end_heading + np.pi, 2 * np.pi) - np.pi)
        cost += p.heading_weight * heading_error
        if not height_map.is_flat:
            heights = height_map.height_at(np.concatenate([np.full((len(xs), 1), x), xs], 1),
                                           np.concatenate([np.full((len(ys), 1), y), ys], 1))
            step = np.maximum(np.abs(self.arcs[:, :1]) * (p.horizon / p.samples), 1e-6)
            gradient = np.abs(np.diff(heights, axis=1)) / step
            slope = self._slope_under(xs, ys).max(axis=1)
            cost += p.gradient_weight * gradient.mean(axis=1)
            cost += p.slope_weight * np.maximum(slope - p.safe_slope, 0.0)
        return cost

    def _slope_under(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """The height map's per-sample slope at the nearest sample to each point."""
        height_map = self.env.height_map
        x_min, _, y_min, _ = height_map.extent
        n_y, n_x = height_map.slope.shape
        i = np.clip(np.rint((xs - x_min) / height_map.spacing).astype(np.intp), 0, n_x - 1)
        j = np.clip(np.rint((ys - y_min) / height_map.spacing).astype(np.intp), 0, n_y - 1)
        return height_map.slope[j, i]

    def __call__(self, observation: Any = None) -> np.ndarray:
        """The first action of the cheapest arc from the robot's current pose."""
        (x, y, _), quat = self.env.robot_pose()
        best = int(np.argmin(self.arc_costs(x, y, self.env.heading(quat))))
        return self.arcs[best].astype(np.float32)
