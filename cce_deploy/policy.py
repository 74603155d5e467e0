"""``policy.pt``, the deterministic policy a training run saves: its writer and its reader.

``algos/reinforce.py``, ``algos/ppo.py`` and ``algos/sac.py`` write ``<run folder>/policy.pt``
(and ``args.json``) with ``--save-model``, through :func:`save_policy`; :func:`load_policy`
reads it back as a :class:`Policy`, ``policy(obs) -> action``, and
:meth:`Policy.as_module` gives the whole of it as one ``torch.nn.Module`` to trace or export
(:func:`cce_deploy.export_onnx`). Only numpy and torch are needed, and torch only once a
policy is saved or loaded.

``policy.pt`` (format ``cce-rl/policy-v1``)
    A ``torch.save``'d dict of tensors, strings, numbers and lists only, so it loads with
    ``torch.load(path, weights_only=True)`` (no pickled code runs, and no class of the
    training script is needed). It describes the deterministic actor, an MLP::

        x = obs                                  # shape (..., *observation_shape)
        x = clip((x - obs_mean) / sqrt(obs_var + obs_epsilon), -obs_clip, obs_clip)
                                                 # only if obs_normalization is set (float64)
        u = W_n(act(... act(W_1 x + b_1) ...)) + b_n    # float32 Linear layers
        # a Box action space:
        y = clip(u, -1, 1)  if squash == "clip"  # REINFORCE, PPO: the Gaussian's mean
            tanh(u)         if squash == "tanh"  # SAC: the squashed mean
        action = clip(action_low + (y + 1) / 2 * (action_high - action_low),
                      action_low, action_high)   # float32
        # a Discrete action space:
        action = action_low[0] + argmax(u)  if squash == "argmax"   # u: the logits; an int

    Keys: ``format``, ``algo``, ``env_id``, ``observation_shape`` (list of int),
    ``action_low``/``action_high``, ``activation`` (``"relu"`` or ``"tanh"``), ``squash``
    (``"clip"``, ``"tanh"`` or ``"argmax"``), ``weights``/``biases`` (lists of tensors,
    ``weights[i]`` of shape ``(out, in)`` as in ``torch.nn.Linear``), ``obs_normalization``
    (``None`` or a dict ``mean``, ``var``, ``epsilon``, ``clip``), ``agent_state_dict`` (every
    network the script trained, for inspection or resuming; the actor above is what
    evaluation needs) and ``args`` (the script's arguments, also in ``args.json``).

    ``action_low``/``action_high`` are, for ``clip`` and ``tanh``, the bounds of the env's
    ``Box`` (lists of float, one per action dimension, finite); for ``argmax`` the first and
    the last action of the env's ``Discrete`` space, ``[start]`` and ``[start + n - 1]``
    (one int each; ``n``, the number of actions, is the actor's number of outputs).

    Why not TorchScript: ``torch.jit`` is deprecated in the installed torch (2.13) and a
    TorchScript/pickle file needs ``weights_only=False`` to load; a plain MLP description is
    safe to load, stable across torch versions, and enough for every actor in ``algos/``.
"""

from __future__ import annotations

import io
import json
import math
import os
import pickle
import warnings
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cce_deploy.files import UnreadableFileError, atomic_write

if TYPE_CHECKING:  # torch is imported where a policy is saved or loaded
    from cce_deploy.module import PolicyModule

__all__ = [
    "ACTIVATIONS", "POLICY_FORMAT", "SQUASHES", "Policy", "check_action_bounds", "load_policy",
    "save_policy",
]

POLICY_FORMAT = "cce-rl/policy-v1"
#: The activations between the actor's Linear layers.
ACTIVATIONS = ("relu", "tanh")
#: How the actor's output becomes an action: ``clip`` and ``tanh`` into a Box, ``argmax`` of
#: the logits of a Discrete space.
SQUASHES = ("clip", "tanh", "argmax")


def _linear_layers(actor: Any, activation: str) -> tuple[list[Any], list[Any]]:
    """The Linear layers of an ``nn.Sequential`` MLP; checks one activation between them."""
    import torch

    activation_type = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}[activation]
    modules = list(actor.children()) if isinstance(actor, torch.nn.Sequential) else None
    if not modules:
        raise TypeError(f"actor must be a non-empty torch.nn.Sequential MLP, got {actor!r}")
    weights, biases = [], []
    expect_linear = True
    for module in modules:
        if expect_linear and isinstance(module, torch.nn.Linear) and module.bias is not None:
            weights.append(module.weight.detach().cpu().clone())
            biases.append(module.bias.detach().cpu().clone())
        elif not expect_linear and isinstance(module, activation_type):
            pass
        else:
            raise TypeError(
                f"actor must alternate Linear (with bias) and {activation_type.__name__} "
                f"layers, starting and ending with Linear; found {module!r}"
            )
        expect_linear = not expect_linear
    if expect_linear:
        raise TypeError("actor must end with a Linear layer (the mean head)")
    return weights, biases


def _discrete_bounds(action_low: Any, action_high: Any, outputs: int
                     ) -> tuple[list[int], list[int]]:
    """``[start], [start + n - 1]`` of an argmax policy with ``outputs`` logits (``start``
    0 when both bounds are None); a ``ValueError`` unless the bounds are one integer each
    and span exactly ``outputs`` actions."""
    if action_low is None and action_high is None:
        return [0], [outputs - 1]
    low = np.asarray(action_low, dtype=np.float64).reshape(-1)
    high = np.asarray(action_high, dtype=np.float64).reshape(-1)
    if (low.size != 1 or high.size != 1 or not np.isfinite(low[0]) or not np.isfinite(high[0])
            or low[0] != round(low[0]) or high[0] != round(high[0])
            or abs(low[0]) > 2**53 or abs(high[0]) > 2**53):
        raise ValueError(f"squash 'argmax' takes action_low and action_high as one integer "
                         f"each, the Discrete space's first and last action (start and start + "
                         f"n - 1), got {low.tolist()} and {high.tolist()}")
    if high[0] - low[0] + 1 != outputs:
        raise ValueError(f"the actor outputs {outputs} logits but actions {int(low[0])} to "
                         f"{int(high[0])} are {int(high[0] - low[0] + 1)}: an argmax policy has "
                         "one logit per action")
    return [int(low[0])], [int(high[0])]


def save_policy(
    path: str | os.PathLike[str],
    actor: Any,
    *,
    algo: str,
    env_id: str,
    observation_shape: Sequence[int],
    action_low: Any = None,
    action_high: Any = None,
    activation: str,
    squash: str,
    args: Mapping[str, Any],
    obs_normalization: Mapping[str, Any] | None = None,
    agent_state_dict: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``policy.pt`` (and ``args.json`` beside it) in the format of this module.

    Args:
        path: the file to write, or a run directory (then ``<dir>/policy.pt``).
        actor: ``torch.nn.Sequential`` of ``Linear`` layers with one ``activation`` module
            between consecutive ones; maps (normalised) observations to the pre-squash
            action ``u`` in ``[-1, 1]`` units (``clip``, ``tanh``), or to one logit per
            action (``argmax``).
        algo, env_id: recorded for the evaluation harness.
        observation_shape: the env's observation shape.
        action_low, action_high: ``clip``, ``tanh``: the bounds of the env's ``Box`` action
            space (finite; required). ``argmax``: the ``Discrete`` space's first and last
            action, ``space.start`` and ``space.start + space.n - 1``; both omitted, actions
            are ``0 .. n - 1``.
        activation: ``"relu"`` or ``"tanh"``.
        squash: ``"clip"`` (Gaussian mean clipped), ``"tanh"`` (SAC's squash) or
            ``"argmax"`` (a categorical policy's most likely action).
        args: the script's arguments (JSON-serialisable); also written to ``args.json``.
        obs_normalization: ``{"mean", "var", "epsilon", "clip"}`` when the actor was
            trained on normalised observations (e.g. ``NormalizeObservation``).
        agent_state_dict: the full training state (tensors), stored for inspection.

    Returns:
        The path of ``policy.pt``.

    Example (a categorical policy over ``Discrete(3)``)::

        save_policy("runs/r", torch.nn.Sequential(torch.nn.Linear(4, 3)), algo="ppo",
                    env_id="CartPole-v1", observation_shape=[4], activation="tanh",
                    squash="argmax", args={})
    """
    import torch

    if activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {ACTIVATIONS}, got {activation!r}")
    if squash not in SQUASHES:
        raise ValueError(f"squash must be one of {SQUASHES}, got {squash!r}")
    weights, biases = _linear_layers(actor, activation)
    outputs = weights[-1].shape[0]
    if squash == "argmax":
        low, high = _discrete_bounds(action_low, action_high, outputs)
    else:
        if action_low is None or action_high is None:
            raise ValueError(f"squash {squash!r} needs action_low and action_high, the bounds "
                             "of the env's Box action space")
        low_array = np.asarray(action_low, dtype=np.float64).reshape(-1)
        high_array = np.asarray(action_high, dtype=np.float64).reshape(-1)
        check_action_bounds(low_array, high_array)
        if outputs != low_array.size:
            raise ValueError(f"the actor outputs {outputs} values but the action space has "
                             f"{low_array.size} dimensions")
        low, high = low_array.tolist(), high_array.tolist()
    normalization = None
    if obs_normalization is not None:
        normalization = {
            "mean": torch.as_tensor(np.asarray(obs_normalization["mean"]), dtype=torch.float64),
            "var": torch.as_tensor(np.asarray(obs_normalization["var"]), dtype=torch.float64),
            "epsilon": float(obs_normalization["epsilon"]),
            "clip": float(obs_normalization["clip"]),
        }
    args_json = json.loads(json.dumps(dict(args), default=str))
    payload = {
        "format": POLICY_FORMAT,
        "algo": str(algo),
        "env_id": str(env_id),
        "observation_shape": [int(n) for n in observation_shape],
        "action_low": low,
        "action_high": high,
        "activation": activation,
        "squash": squash,
        "weights": weights,
        "biases": biases,
        "obs_normalization": normalization,
        "agent_state_dict": {k: v.detach().cpu().clone()
                             for k, v in (agent_state_dict or {}).items()},
        "args": args_json,
    }
    path = Path(path)
    if path.is_dir():
        path = path / "policy.pt"
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write(path, buffer.getvalue())
    atomic_write(path.parent / "args.json", json.dumps(args_json, indent=2, sort_keys=True) + "\n")
    return path


_FLOAT32_MAX = float(np.finfo(np.float32).max)


def check_action_bounds(low: Any, high: Any) -> None:
    """A ``ValueError`` unless ``low`` and ``high`` are one-dimensional, of one length,
    ``low <= high``, and the actions between them computable in float32 (the policy's
    arithmetic): both bounds and the span ``high - low`` finite and within float32's range.
    An unbounded ``Box`` (e.g. +-1.7e308) is not an action range: its span overflows and
    every action would be NaN. :func:`save_policy` and :func:`load_policy` check it; a
    script can check its env's action space with it before training.

    >>> check_action_bounds([-1.0, 0.0], [1.0, 2.0])
    >>> check_action_bounds([-1.7e308], [1.7e308])
    Traceback (most recent call last):
    ValueError: the action bounds must lie within float32's range (+-3.403e+38) ...
    """
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    if (low.ndim != 1 or low.shape != high.shape or not np.all(np.isfinite(low))
            or not np.all(np.isfinite(high)) or np.any(low > high)):
        raise ValueError(f"the action bounds must be finite, of one length, and low <= high, "
                         f"got low={low.tolist()} high={high.tolist()}")
    with np.errstate(over="ignore"):  # an overflow is what this looks for
        span = high - low
    if (np.any(np.abs(low) > _FLOAT32_MAX) or np.any(np.abs(high) > _FLOAT32_MAX)
            or not np.all(np.isfinite(span)) or np.any(span > _FLOAT32_MAX)):
        raise ValueError(f"the action bounds must lie within float32's range (+-{_FLOAT32_MAX:.4g}"
                         f") with a finite span high - low, got low={low.tolist()} "
                         f"high={high.tolist()}: an unbounded Box is not an action range "
                         "(its actions would be NaN); bound the action space")


class Policy:
    """A deterministic policy loaded by :func:`load_policy`: ``policy(obs) -> action``.

    Accepts one observation (shape ``observation_shape``) or a batch (``(B, *shape)``).
    A Box policy (``squash`` ``"clip"`` or ``"tanh"``) returns float32 actions inside the
    action box, shape ``(N,)`` or ``(B, N)``; an ``"argmax"`` policy returns the action of a
    Discrete space, an ``int``, or an int64 array of shape ``(B,)``. Attributes: ``algo``,
    ``env_id``, ``args`` (dict), ``squash``, ``observation_shape``, ``action_low``,
    ``action_high`` (float32 arrays; int64 ``[start]`` and ``[start + n - 1]`` for argmax),
    ``meta`` (the whole payload but the tensors).

    :meth:`as_module` is the same computation as one ``torch.nn.Module``; calling the policy
    runs that module, so a traced or exported copy gives the actions the policy gives.
    """

    def __init__(self, payload: Mapping[str, Any]) -> None:
        _check_policy_payload(payload)
        self.algo: str = payload["algo"]
        self.env_id: str = payload["env_id"]
        self.args: dict[str, Any] = dict(payload["args"])
        self.squash: str = payload["squash"]
        self.observation_shape = tuple(payload["observation_shape"])
        bounds_type = np.int64 if self.squash == "argmax" else np.float32
        self.action_low = np.asarray(payload["action_low"], dtype=bounds_type)
        self.action_high = np.asarray(payload["action_high"], dtype=bounds_type)
        self.meta = {k: v for k, v in payload.items()
                     if k not in ("weights", "biases", "agent_state_dict", "obs_normalization")}
        from cce_deploy.module import PolicyModule

        self._module = PolicyModule(payload).eval().requires_grad_(False)

    @property
    def discrete(self) -> bool:
        """Whether the actions are a Discrete space's (``squash == "argmax"``)."""
        return self.squash == "argmax"

    def as_module(self) -> PolicyModule:
        """The policy as a new ``torch.nn.Module`` (:class:`cce_deploy.module.PolicyModule`):
        observation normalisation, the MLP, the squash and the rescaling to the action
        bounds, so that ``torch.export``, ``torch.jit.trace`` or an ONNX export of it give
        the actions this policy gives. It takes a batch, ``(B, *observation_shape)`` (any
        float dtype), and returns ``(B, N)`` float32 actions, or ``(B,)`` int64 ones for
        argmax. It is in eval mode with its parameters frozen (``requires_grad_()`` to
        fine-tune it); changing the copy leaves the policy as it is."""
        import copy

        return copy.deepcopy(self._module)

    def __call__(self, obs: np.ndarray) -> np.ndarray | int:
        import torch

        x = np.asarray(obs, dtype=np.float64)
        single = x.shape == self.observation_shape
        if not single and x.shape[1:] != self.observation_shape:
            raise ValueError(f"expected an observation of shape {self.observation_shape} or a "
                             f"batch of them, got shape {x.shape}")
        with torch.inference_mode():
            action = self._module(torch.from_numpy(x.reshape(-1, *self.observation_shape)))
        action = action.numpy()
        if not single:
            return action
        return int(action[0]) if self.discrete else action[0]


def load_policy(path: str | os.PathLike[str]) -> Policy:
    """Load ``policy.pt`` (a file or its run directory) as a callable ``obs -> action``.

    Example (``policy`` maps observations to actions inside the env's box)::

        policy = load_policy("runs/my_run")
        action = policy(obs)            # or policy(batch_of_obs)
        module = policy.as_module()     # the same, as a torch.nn.Module (batches)
    """
    import torch

    path = Path(path)
    if path.is_dir():
        path = path / "policy.pt"
    if not path.is_file():
        raise FileNotFoundError(f"no policy checkpoint at {path}")
    try:
        with warnings.catch_warnings():  # a foreign pickle's protocol: the refusal says more
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        # torch's message advises retrying with weights_only=False, i.e. running whatever
        # code the file holds: a policy-v1 file never needs that, so only its cause is kept.
        text = str(error)
        cause = text.split("WeightsUnpickler error:")[-1].split("Check the documentation")[0]
        cause = " ".join(cause.split()) or type(error).__name__
        raise UnreadableFileError(path, f"refused: not a {POLICY_FORMAT} file, which holds "
                                        f"tensors and plain data only ({cause}); it is not "
                                        "loaded any other way, since that could run code"
                                  ) from None
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError) as error:
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise UnreadableFileError(path, f"not a readable {POLICY_FORMAT} checkpoint, e.g. "
                                        f"truncated ({reason})") from None
    try:
        return Policy(payload)
    except ValueError as error:
        raise UnreadableFileError(path, str(error)) from None


def _check_policy_payload(payload: Any) -> None:
    """Raise a ``ValueError`` saying what is wrong unless ``payload`` is a whole, finite
    :data:`POLICY_FORMAT` actor: the keys and types of the module docstring, layer shapes
    that chain from the observation to the action, finite weights and bounds, ``low <= high``
    (one action per logit for argmax)."""
    import torch

    if not isinstance(payload, Mapping) or payload.get("format") != POLICY_FORMAT:
        found = payload.get("format") if isinstance(payload, Mapping) else type(payload).__name__
        raise ValueError(f"not a {POLICY_FORMAT} checkpoint: format={found!r}")
    kinds = {"algo": str, "env_id": str, "observation_shape": list, "action_low": list,
             "action_high": list, "activation": str, "squash": str, "weights": list,
             "biases": list, "args": Mapping}
    wrong = [f"{key} (a {kind.__name__})" for key, kind in kinds.items()
             if not isinstance(payload.get(key), kind)]
    if wrong:
        raise ValueError(f"the checkpoint lacks, or has the wrong type of: {', '.join(wrong)}")
    if payload["activation"] not in ACTIVATIONS or payload["squash"] not in SQUASHES:
        raise ValueError(f"activation must be one of {ACTIVATIONS} and squash one of "
                         f"{SQUASHES}, got {payload['activation']!r} and {payload['squash']!r}")
    shape = payload["observation_shape"]
    if not shape or not all(isinstance(n, int) and n >= 1 for n in shape):
        raise ValueError(f"observation_shape must be positive integers, got {shape}")
    weights, biases = payload["weights"], payload["biases"]
    inputs = math.prod(shape)
    if not weights or len(weights) != len(biases):
        raise ValueError(f"weights and biases must be non-empty lists of one length, got "
                         f"{len(weights)} and {len(biases)}")
    for i, (weight, bias) in enumerate(zip(weights, biases, strict=True)):
        if not (isinstance(weight, torch.Tensor) and isinstance(bias, torch.Tensor)
                and weight.is_floating_point() and bias.is_floating_point()
                and weight.ndim == 2 and weight.shape[1] == inputs
                and tuple(bias.shape) == (weight.shape[0],)):
            raise ValueError(f"layer {i}: expected a float weight of shape (out, {inputs}) and "
                             f"a bias of shape (out,), got "
                             f"{getattr(weight, 'shape', type(weight).__name__)} and "
                             f"{getattr(bias, 'shape', type(bias).__name__)}")
        if not (torch.isfinite(weight).all() and torch.isfinite(bias).all()):
            raise ValueError(f"layer {i} holds NaN or infinite weights")
        inputs = weight.shape[0]
    if payload["squash"] == "argmax":
        _discrete_bounds(payload["action_low"], payload["action_high"], inputs)
    else:
        try:
            low = np.asarray(payload["action_low"], dtype=np.float64)
            high = np.asarray(payload["action_high"], dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            raise ValueError("action_low and action_high must be lists of numbers") from None
        check_action_bounds(low, high)
        if inputs != low.size:
            raise ValueError(f"the actor outputs {inputs} values but the action bounds have "
                             f"{low.size}")
    normalization = payload.get("obs_normalization")
    if normalization is not None:
        try:
            mean = np.asarray(normalization["mean"], dtype=np.float64)
            var = np.asarray(normalization["var"], dtype=np.float64)
            epsilon, clip = float(normalization["epsilon"]), float(normalization["clip"])
        except (KeyError, TypeError, ValueError):
            raise ValueError("obs_normalization must hold mean, var, epsilon and clip") from None
        if (mean.shape != tuple(shape) or var.shape != tuple(shape)
                or not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)))
                or np.any(var < 0) or not epsilon > 0 or not clip > 0
                or not math.isfinite(epsilon) or not math.isfinite(clip)):
            raise ValueError(f"obs_normalization must be finite, of the observation's shape "
                             f"{tuple(shape)}, with var >= 0 and epsilon, clip > 0")
