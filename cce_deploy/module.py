"""A saved policy as one ``torch.nn.Module``, from the observation to the env's action.

:meth:`cce_deploy.Policy.as_module` returns it; :class:`~cce_deploy.Policy` itself runs it,
so the module, a ``torch.export`` or ``torch.jit.trace`` of it and its ONNX export
(:func:`cce_deploy.export_onnx`) compute what ``load_policy(run)(obs)`` computes: nothing of
the policy stays outside the network.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

__all__ = ["PolicyModule"]


class PolicyModule(nn.Module):
    """``policy.pt``'s actor (format: :mod:`cce_deploy.policy`) as a module:
    ``(B, *observation_shape)`` observations of any float dtype in, actions out.

    1. observation normalisation with the run's statistics, in float64 as in training
       (``(x - mean) / sqrt(var + epsilon)``, clipped to ``[-clip, clip]``), if the run
       normalised observations;
    2. the MLP, in float32;
    3. ``clip`` or ``tanh`` into ``[-1, 1]``, then the rescaling to ``[action_low,
       action_high]``: ``(B, N)`` float32 actions; or, for ``argmax``, the most likely
       action of the Discrete space (``start + argmax``, the first maximum on a tie):
       ``(B,)`` int64.

    Attributes: ``squash``, ``observation_shape``, ``normalizes`` (bool), ``actor`` (the
    ``nn.Sequential`` MLP), and as buffers ``obs_mean``, ``obs_std`` (``sqrt(var +
    epsilon)``), ``action_low``, ``action_span``, ``action_high`` (Box) or ``action_start``
    (Discrete).

    Example:
        >>> import tempfile
        >>> from cce_deploy import load_policy, save_policy
        >>> run = tempfile.mkdtemp()
        >>> actor = torch.nn.Sequential(torch.nn.Linear(3, 8), torch.nn.Tanh(),
        ...                             torch.nn.Linear(8, 2))
        >>> _ = save_policy(run, actor, algo="ppo", env_id="MyEnv-v0", observation_shape=[3],
        ...                 action_low=[-2.0, 0.0], action_high=[2.0, 1.0], activation="tanh",
        ...                 squash="clip", args={})
        >>> policy = load_policy(run)
        >>> module = policy.as_module()
        >>> observations = torch.randn(5, 3)
        >>> actions = module(observations)
        >>> actions.shape, actions.dtype
        (torch.Size([5, 2]), torch.float32)
        >>> bool((actions.numpy() == policy(observations.numpy())).all())
        True
    """

    def __init__(self, payload: Mapping[str, Any]) -> None:
        super().__init__()
        self.squash: str = payload["squash"]
        self.observation_shape = tuple(payload["observation_shape"])
        activation = {"relu": nn.ReLU, "tanh": nn.Tanh}[payload["activation"]]
        layers: list[nn.Module] = []
        for i, (weight, bias) in enumerate(zip(payload["weights"], payload["biases"],
                                               strict=True)):
            if i:
                layers.append(activation())
            linear = nn.Linear(weight.shape[1], weight.shape[0])
            with torch.no_grad():
                linear.weight.copy_(weight)
                linear.bias.copy_(bias)
            layers.append(linear)
        self.actor = nn.Sequential(*layers)
        normalization = payload.get("obs_normalization")
        self.normalizes = normalization is not None
        if normalization is not None:
            var = torch.as_tensor(normalization["var"], dtype=torch.float64)
            self.register_buffer("obs_mean", torch.as_tensor(normalization["mean"],
                                                             dtype=torch.float64).clone())
            self.register_buffer("obs_std", torch.sqrt(var + float(normalization["epsilon"])))
            self.obs_clip = float(normalization["clip"])
        if self.squash == "argmax":
            self.register_buffer("action_start",
                                 torch.tensor(int(payload["action_low"][0]), dtype=torch.int64))
        else:
            low = torch.tensor(payload["action_low"], dtype=torch.float32)
            high = torch.tensor(payload["action_high"], dtype=torch.float32)
            self.register_buffer("action_low", low)
            self.register_buffer("action_span", high - low)  # in float32, as the env's box
            self.register_buffer("action_high", high)

    def actor_output(self, observation: torch.Tensor) -> torch.Tensor:
        """``u``, the MLP's output before the squash (the logits of an argmax policy)."""
        x = observation
        if self.normalizes:
            x = x.to(torch.float64)
            x = torch.clamp((x - self.obs_mean) / self.obs_std, -self.obs_clip, self.obs_clip)
        return self.actor(x.to(torch.float32).flatten(1))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        u = self.actor_output(observation)
        if self.squash == "argmax":
            return torch.argmax(u, dim=-1) + self.action_start
        y = torch.tanh(u) if self.squash == "tanh" else torch.clamp(u, -1.0, 1.0)
        action = self.action_low + (y + 1.0) / 2.0 * self.action_span
        # Elementwise bounds as Max and Min (ONNX's Clip takes scalar bounds only).
        return torch.minimum(torch.maximum(action, self.action_low), self.action_high)
