"""The paper's sample accounting, shared by the single-env and vector wrappers.

Counts samples (transitions), episodes started and finished, and the budget ``E * T`` of the
finished episodes. An episode is finished when it ended (terminated, truncated, or reached
``T``) or when a ``reset`` abandoned it; the episode in progress is not counted, so its steps
not yet taken are never "saved".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from cce_wrappers.outcomes import SuccessKey, episode_success, success_keys


@dataclasses.dataclass
class EpisodeCounts:
    """The episode counters, in one object: they change once per episode, and a wrapper
    instance with fewer attributes keeps its hot ``step`` reads fast (CPython shares an
    instance's attribute layout only up to 30 attributes)."""

    started: int = 0
    finished: int = 0
    succeeded: int = 0
    samples_in_finished: int = 0
    samples_in_successes: int = 0


class EpisodeAccounting:
    """Counters and the ``budget_saved`` read-outs; the host counts starts in
    ``_episodes.started`` and calls :meth:`_finish_episode` at every end."""

    max_episode_steps: int | None

    def _init_accounting(self, max_episode_steps: int | None,
                         success_key: SuccessKey | None) -> None:
        self.max_episode_steps = max_episode_steps
        #: The info keys read for an episode's success, in order (see ``success_key``).
        self.success_key: tuple[str, ...] = success_keys(success_key)
        self.samples_used = 0
        self._episodes = EpisodeCounts()

    @property
    def episodes_started(self) -> int:
        """Episodes begun (resets; under a vector env, sub-env resets)."""
        return self._episodes.started

    @property
    def episodes_finished(self) -> int:
        """Episodes that ended (terminated, truncated, or at ``T``) or that a reset abandoned."""
        return self._episodes.finished

    @property
    def episodes_succeeded(self) -> int:
        """Finished episodes whose last step's ``info`` reports success (``success_key``)."""
        return self._episodes.succeeded

    def _episode_success(self, info: Mapping[str, Any]) -> bool | None:
        return episode_success(info, self.success_key)

    def _finish_episode(self, length: int, success: bool | None) -> None:
        counts = self._episodes
        counts.finished += 1
        counts.samples_in_finished += length
        if success:
            counts.succeeded += 1
            counts.samples_in_successes += length

    def _budget(self) -> int:
        """The sample budget of the finished episodes, ``episodes_finished * T``."""
        if self.max_episode_steps is None:
            raise ValueError(
                "budget_saved needs the episode step limit T, but the env has no "
                "spec.max_episode_steps: pass max_episode_steps= to the wrapper"
            )
        return self._episodes.finished * self.max_episode_steps

    @property
    def budget_saved(self) -> float:
        """``1 - samples / (episodes * T)`` over the finished episodes; 0.0 before the first.

        The episode in progress is left out, steps and budget: its steps not yet taken are
        not saved. At an episode's last step this is ``1 - samples_used / (episodes_started *
        T)``, the paper's budget saved.
        """
        budget = self._budget()
        return 1.0 - self._episodes.samples_in_finished / budget if budget else 0.0

    @property
    def budget_saved_by_success(self) -> float:
        """The part of :attr:`budget_saved` saved by episodes that reached their goal.

        ``sum(T - length) / (episodes_finished * T)`` over the finished episodes whose last
        step's ``info`` reports success (the wrapper's ``success_key``).
        """
        budget = self._budget()
        if not budget:
            return 0.0
        counts = self._episodes
        saved = counts.succeeded * self.max_episode_steps - counts.samples_in_successes
        return saved / budget

    @property
    def budget_saved_by_failure(self) -> float:
        """The rest of :attr:`budget_saved`: finished episodes that did not succeed.

        Flip-overs, leaving the region, any other termination or truncation before ``T``,
        every early end of an env that reports no success (the wrapper cannot tell a goal
        from a crash), and an episode abandoned by a ``reset`` mid-way. The two parts always
        sum to :attr:`budget_saved`.
        """
        return self.budget_saved - self.budget_saved_by_success
