"""Confidence-Controlled Exploration (CCE) as Gymnasium wrappers.

The wrappers mark trajectory boundaries in ``info``; any learner that updates at each
marked step gets CCE's entropy-controlled trajectory lengths (or a fixed-length baseline)
without other changes. See README.md for the protocol.
"""

from cce_wrappers.entropy import (
    categorical_entropy,
    clipped_gaussian_entropy,
    diagonal_gaussian_entropy,
    gaussian_entropy,
    tanh_gaussian_entropy,
)
from cce_wrappers.keys import POLICY_ENTROPY, TRAJECTORY_BOUNDARY, TRAJECTORY_LENGTH
from cce_wrappers.outcomes import budget_saved_by_success, episode_success
from cce_wrappers.probes import (
    FixedProbeStates,
    GridProbeStates,
    ProbeStates,
    ReservoirProbeStates,
)
from cce_wrappers.schedule import (
    EntropyMapping,
    EntropyToLength,
    linear_mapping,
    schedule_for_horizon,
)
from cce_wrappers.vector import trajectory_boundaries
from cce_wrappers.wrappers import (
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    TrajectoryBoundaryWrapper,
)

__version__ = "0.1.0"

__all__ = [
    "POLICY_ENTROPY",
    "TRAJECTORY_BOUNDARY",
    "TRAJECTORY_LENGTH",
    "ConfidenceControlledExploration",
    "EntropyMapping",
    "EntropyToLength",
    "FixedProbeStates",
    "FixedTrajectoryLength",
    "GridProbeStates",
    "ProbeStates",
    "ReservoirProbeStates",
    "TrajectoryBoundaryWrapper",
    "budget_saved_by_success",
    "categorical_entropy",
    "clipped_gaussian_entropy",
    "diagonal_gaussian_entropy",
    "episode_success",
    "gaussian_entropy",
    "linear_mapping",
    "schedule_for_horizon",
    "tanh_gaussian_entropy",
    "trajectory_boundaries",
]
