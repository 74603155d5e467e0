"""Confidence-Controlled Exploration (CCE) as Gymnasium wrappers.

The wrappers mark trajectory boundaries in ``info``; any learner that updates at each marked
step gets CCE's entropy-controlled trajectory lengths (or a fixed or random-length baseline)
without other changes: single-env wrappers in :mod:`cce_wrappers.wrappers`, their vector forms
in :mod:`cce_wrappers.vector`, and :func:`check_wrapper_order` for the stack a learner was
given. The concepts page of the docs ("docs/concepts.md") explains the protocol.
"""

from cce_wrappers.diagnostics import AbandonedTrajectoryWarning, ConstantTrajectoryLengthWarning
from cce_wrappers.entropy import (
    categorical_entropy,
    clipped_gaussian_entropy,
    diagonal_gaussian_entropy,
    gaussian_entropy,
    tanh_gaussian_entropy,
)
from cce_wrappers.keys import POLICY_ENTROPY, TRAJECTORY_BOUNDARY, TRAJECTORY_LENGTH
from cce_wrappers.order import check_wrapper_order
from cce_wrappers.outcomes import DEFAULT_SUCCESS_KEYS, budget_saved_by_success, episode_success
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
from cce_wrappers.vector import (
    VectorConfidenceControlledExploration,
    VectorFixedTrajectoryLength,
    VectorRandomTrajectoryLength,
    VectorTrajectoryBoundaryWrapper,
    trajectory_boundaries,
)
from cce_wrappers.wrappers import (
    ConfidenceControlledExploration,
    FixedTrajectoryLength,
    RandomTrajectoryLength,
    TrajectoryBoundaryWrapper,
)

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_SUCCESS_KEYS",
    "POLICY_ENTROPY",
    "TRAJECTORY_BOUNDARY",
    "TRAJECTORY_LENGTH",
    "AbandonedTrajectoryWarning",
    "ConfidenceControlledExploration",
    "ConstantTrajectoryLengthWarning",
    "EntropyMapping",
    "EntropyToLength",
    "FixedProbeStates",
    "FixedTrajectoryLength",
    "GridProbeStates",
    "ProbeStates",
    "RandomTrajectoryLength",
    "ReservoirProbeStates",
    "TrajectoryBoundaryWrapper",
    "VectorConfidenceControlledExploration",
    "VectorFixedTrajectoryLength",
    "VectorRandomTrajectoryLength",
    "VectorTrajectoryBoundaryWrapper",
    "budget_saved_by_success",
    "categorical_entropy",
    "check_wrapper_order",
    "clipped_gaussian_entropy",
    "diagonal_gaussian_entropy",
    "episode_success",
    "gaussian_entropy",
    "linear_mapping",
    "schedule_for_horizon",
    "tanh_gaussian_entropy",
    "trajectory_boundaries",
]
