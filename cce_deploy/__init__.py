"""Deploy a trained policy: load it, run it, export it, with numpy and torch only.

A training run of ``algos/`` with ``--save-model`` leaves ``<run folder>/policy.pt``, the
deterministic policy (format: :mod:`cce_deploy.policy`). On the machine that runs it - a
robot, a service - this package is all that is needed: neither gymnasium nor the training
code nor the rest of the project.

- :func:`load_policy` reads it as a :class:`Policy`, ``policy(obs) -> action``: one
  observation or a batch, actions inside the env's bounds (an ``int`` for a Discrete space).
- :meth:`Policy.as_module` is the whole policy as one ``torch.nn.Module``
  (:class:`cce_deploy.module.PolicyModule`): the run's observation normalisation, the MLP,
  the squash and the rescaling to the action bounds, so that ``torch.export`` or
  ``torch.jit.trace`` of it gives the policy's actions.
- :func:`export_onnx` writes it as an ONNX model, after checking that onnxruntime's actions
  are the policy's (the ``export`` extra: ``pip install "cce-rl[export]"``;
  :mod:`cce_deploy.export`, also ``python -m cce_deploy.export RUN_DIR OUT.onnx``).
- :func:`save_policy` is the writer the training scripts use.

``cce_experiments.formats`` re-exports :func:`load_policy`, :func:`save_policy` and
:class:`Policy`, beside the run's other files.

Example::

    from cce_deploy import export_onnx, load_policy

    policy = load_policy("runs/my_run")
    action = policy(obs)                          # numpy in, numpy out
    module = policy.as_module()                   # (B, *obs_shape) tensor in
    export_onnx("runs/my_run", "policy.onnx")     # input "observation", output "action"
"""

from __future__ import annotations

from typing import Any

from cce_deploy.files import UnreadableFileError
from cce_deploy.policy import (
    POLICY_FORMAT,
    Policy,
    check_action_bounds,
    load_policy,
    save_policy,
)

__all__ = [
    "POLICY_FORMAT",
    "ExportMismatchError",
    "Policy",
    "PolicyModule",
    "UnreadableFileError",
    "check_action_bounds",
    "export_onnx",
    "load_policy",
    "save_policy",
]


def __getattr__(name: str) -> Any:
    # Imported when first used: PolicyModule subclasses torch.nn.Module, and a reader of the
    # run files that never touches a policy (the report) does without torch; the export
    # module runs as a command (python -m cce_deploy.export), which it could not if the
    # package had imported it already.
    if name == "PolicyModule":
        from cce_deploy.module import PolicyModule

        return PolicyModule
    if name in ("export_onnx", "ExportMismatchError"):
        from cce_deploy import export

        return getattr(export, name)
    raise AttributeError(f"module 'cce_deploy' has no attribute {name!r}")
