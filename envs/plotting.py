"""Top-down figures of robot paths over a height map (for the results figures).

Example:
    >>> import gymnasium as gym
    >>> from cce_envs.plotting import plot_paths
    >>> env = gym.make("cce_envs:cce/HuskyUneven-v0", terrain_seed=10_000)
    >>> obs, info = env.reset(seed=0)
    >>> path = [info["position"]]
    >>> for _ in range(20):
    ...     obs, reward, terminated, truncated, info = env.step([1.0, 0.0])
    ...     path.append(info["position"])
    >>> ax = plot_paths(env.unwrapped.height_map, [path], goals=[env.unwrapped.goal])
    >>> ax.images[0].get_extent()
    [-50.0, 50.0, -50.0, 50.0]
    >>> ax.figure.savefig("/dev/null", format="png")
    >>> env.close()
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cce_envs.terrain import HeightMap

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["plot_paths", "plot_trials"]


def plot_paths(
    height_map: HeightMap,
    paths: Sequence[Sequence[Sequence[float]]],
    *,
    goals: Sequence[Sequence[float]] | None = None,
    labels: Sequence[str] | None = None,
    goal_radius: float = 1.0,
    margin: float = 5.0,
    ax: Axes | None = None,
    cmap: str = "terrain",
) -> Axes:
    """Draw paths seen from above, over the height map shaded by elevation.

    Args:
        height_map: the terrain, e.g. ``env.unwrapped.height_map``.
        paths: one sequence of positions per path; each position is ``(x, y)`` or
            ``(x, y, z)`` (``info["position"]`` of every step). A path starts with a circle
            and ends with a cross.
        goals: goal ``(x, y)`` per path (or one for all), drawn as circles of ``goal_radius``.
        labels: legend entry per path.
        goal_radius: radius of the goal circles, in metres.
        margin: the view spans the paths and goals plus this many metres; ``None`` shows
            the whole region.
        ax: axes to draw on; by default a new figure (not registered with pyplot).
        cmap: matplotlib colormap for the heights.

    Returns:
        The axes; the height image is ``ax.images[0]`` (for a colorbar).
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    if labels is not None and len(labels) != len(paths):
        raise ValueError(f"labels has {len(labels)} entries for {len(paths)} paths")
    if goals is not None and len(goals) not in (1, len(paths)):
        raise ValueError(f"goals has {len(goals)} entries; give 1 or one per path")
    if ax is None:
        ax = Figure(figsize=(5, 5)).add_subplot()
    image = ax.imshow(
        height_map.heights, extent=height_map.extent, origin="lower", cmap=cmap, alpha=0.8
    )
    if not height_map.is_flat:
        x_min, x_max, y_min, y_max = height_map.extent
        n_y, n_x = height_map.heights.shape
        ax.contour(
            np.linspace(x_min, x_max, n_x),
            np.linspace(y_min, y_max, n_y),
            height_map.heights,
            levels=8,
            colors="k",
            linewidths=0.3,
            alpha=0.5,
        )
    points = []
    for k, path in enumerate(paths):
        xy = np.asarray(path, dtype=np.float64)[:, :2]
        points.append(xy)
        (line,) = ax.plot(xy[:, 0], xy[:, 1], lw=1.5, label=None if labels is None else labels[k])
        ax.plot(*xy[0], "o", color=line.get_color(), ms=5)
        ax.plot(*xy[-1], "x", color=line.get_color(), ms=6)
    for goal in goals or ():
        ax.add_patch(Circle(tuple(goal[:2]), goal_radius, fill=False, color="red", lw=1.5))
        points.append(np.asarray(goal, dtype=np.float64)[None, :2])
    if margin is not None and points:
        everything = np.concatenate(points)
        low, high = everything.min(axis=0) - margin, everything.max(axis=0) + margin
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if labels is not None:
        ax.legend(loc="best", fontsize="small")
    image.set_label("height (m)")
    return ax


def plot_trials(trials: Sequence[Mapping[str, Any]], title: str = "") -> Figure:
    """One panel per evaluation trial that recorded its path (``eval.json``'s ``episodes``,
    :func:`cce_envs.evaluation.as_json`): the path over the trial's own terrain, its goal, and
    whether it succeeded. Returns the figure (not registered with pyplot); save it with
    ``figure.savefig(path)``.

    Example:
        >>> trial = {"path": [[0, 0, 0], [3, 1, 0]], "goal": [10.0, 0.0], "success": False,
        ...          "flipped": False, "terrain_seed": None, "path_length": 3.2}
        >>> plot_trials([trial, {**trial, "path": None}]).axes[0].get_title()
        'trial 0: no goal, 3.2 m'
    """
    from matplotlib.figure import Figure

    from cce_envs.terrain import flat_height_map, uneven_height_map

    recorded = [(index, trial) for index, trial in enumerate(trials) if trial.get("path")]
    if not recorded:
        raise ValueError("no trial recorded its path (evaluate with record_paths >= 1)")
    figure = Figure(figsize=(4.2 * len(recorded), 4.4))
    for panel, (index, trial) in enumerate(recorded, start=1):
        seed = trial.get("terrain_seed")
        height_map = flat_height_map() if seed is None else uneven_height_map(seed)
        axis = figure.add_subplot(1, len(recorded), panel)
        plot_paths(height_map, [trial["path"]], goals=[trial["goal"]], ax=axis)
        outcome = ("goal" if trial["success"] else "flipped" if trial.get("flipped")
                   else "no goal")
        axis.set_title(f"trial {index}: {outcome}, {trial['path_length']:.1f} m"
                       + (f", terrain {seed}" if seed is not None else ""), fontsize=9)
    if title:
        figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    return figure
