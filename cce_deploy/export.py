"""A saved policy as an ONNX model, checked against the policy before it is written.

    pip install "cce-rl[export]"                # onnx and onnxruntime
    python -m cce_deploy.export runs/<run> policy.onnx

or, from Python, ``export_onnx("runs/<run>", "policy.onnx")``. The model is
:meth:`cce_deploy.Policy.as_module` (observation normalisation, the MLP, the squash and the
rescaling to the action bounds): input ``observation``, float32 ``(batch,
*observation_shape)``; output ``action``, float32 ``(batch, N)`` or, for a Discrete policy,
int64 ``(batch,)``. Its metadata (``metadata_props``) records the policy's format, algo,
env id, observation shape, squash and action bounds.

It is written through torch's TorchScript-based exporter (``dynamo=False``), which needs
the ``onnx`` package but not ``onnxscript`` (what torch's default, ``torch.export``-based,
exporter needs): one dependency fewer, and every actor of this project is a plain MLP, which
that exporter handles. Before the file is written, onnxruntime runs the model on
observations (the caller's, or 1000 drawn around the run's observation statistics) and the
export is refused unless its actions are those of :func:`cce_deploy.load_policy`: within
``tolerance`` of the half-width of each action dimension (at least ``tolerance``), and the
same Discrete action wherever the two most likely actions' logits differ by more than
``tolerance``.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import io
import json
import os
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from cce_deploy.files import atomic_write
from cce_deploy.policy import POLICY_FORMAT, Policy, load_policy

__all__ = ["EXPORT_DEPENDENCIES", "OPSET_VERSION", "ExportMismatchError", "export_onnx"]

#: The packages an export needs: the ``export`` extra.
EXPORT_DEPENDENCIES = ("onnx", "onnxruntime")
#: The ONNX operator set written (onnxruntime 1.14 and later run it).
OPSET_VERSION = 17
#: Observations the exported model is checked on when the caller gives none.
CHECK_OBSERVATIONS = 1000


class ExportMismatchError(RuntimeError):
    """The exported model's actions differ from the policy's; nothing was written."""


def _export_modules() -> tuple[Any, Any]:
    """``onnx`` and ``onnxruntime``, or an ``ImportError`` in one line naming the extra."""
    missing = [name for name in EXPORT_DEPENDENCIES if importlib.util.find_spec(name) is None]
    if missing:
        raise ImportError(f"export_onnx needs {' and '.join(missing)}, which "
                          f"{'is' if len(missing) == 1 else 'are'} not installed: "
                          'pip install "cce-rl[export]"')
    return importlib.import_module("onnx"), importlib.import_module("onnxruntime")


def default_check_observations(policy: Policy, count: int = CHECK_OBSERVATIONS,
                               seed: int = 0) -> np.ndarray:
    """``count`` float32 observations to check an export on: the run's observation mean plus
    normal noise of twice its std (so that some reach the normalisation's clip), or
    standard normal noise for a run that did not normalise."""
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((count, *policy.observation_shape))
    module = policy.as_module()
    if module.normalizes:
        noise = module.obs_mean.numpy() + 2.0 * module.obs_std.numpy() * noise
    return noise.astype(np.float32)


def _mismatch(policy: Policy, observations: np.ndarray, exported: np.ndarray,
              tolerance: float) -> str | None:
    """How the exported model's actions differ from the policy's, or None where they agree."""
    import torch

    expected = policy(observations)
    if policy.discrete:
        module = policy.as_module()
        with torch.inference_mode():
            logits = module.actor_output(torch.from_numpy(observations)).numpy()
        top_two = np.sort(logits, axis=-1)[:, -2:] if logits.shape[1] > 1 else None
        clear = (np.ones(len(logits), bool) if top_two is None
                 else top_two[:, 1] - top_two[:, 0] > tolerance)
        differing = int(np.sum((exported != expected) & clear))
        return (None if differing == 0 else
                f"{differing} of {len(observations)} actions differ where the policy's most "
                f"likely action leads by more than {tolerance:g} in logit")
    half_width = np.maximum((policy.action_high - policy.action_low) / 2.0, 1.0)
    error = np.max(np.abs(exported.astype(np.float64) - expected) / half_width)
    return (None if error <= tolerance else
            f"the actions differ by up to {error:.3g} of the action half-width (the tolerance "
            f"is {tolerance:g})")


def export_onnx(run_dir: str | os.PathLike[str], path: str | os.PathLike[str], *,
                observations: np.ndarray | None = None, tolerance: float = 1e-5) -> Path:
    """Write the policy of ``run_dir`` (its ``policy.pt``, or that file) as an ONNX model.

    Args:
        run_dir: the run folder holding ``policy.pt`` (or the file itself).
        path: the ``.onnx`` file to write, or a folder (then ``<folder>/policy.onnx``).
        observations: what the export is checked on, ``(B, *observation_shape)``; default
            1000 drawn around the run's observation statistics
            (:func:`default_check_observations`).
        tolerance: the largest difference allowed between onnxruntime's actions and the
            policy's, in half-widths of each action dimension (see the module docstring).

    Returns:
        The path written.

    Raises:
        ImportError: onnx or onnxruntime is missing (``pip install "cce-rl[export]"``).
        ExportMismatchError: onnxruntime's actions are not the policy's (nothing written).
    """
    onnx, onnxruntime = _export_modules()
    import torch

    policy = load_policy(run_dir)
    path = Path(path)
    if path.is_dir():
        path = path / "policy.onnx"
    check = (default_check_observations(policy) if observations is None
             else np.asarray(observations, dtype=np.float32))
    if check.ndim < 2 or check.shape[1:] != policy.observation_shape:
        raise ValueError(f"observations must be a batch of shape (B, "
                         f"{', '.join(map(str, policy.observation_shape))}), got {check.shape}")
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        # torch 2.13 deprecates this exporter in favour of one that needs onnxscript; the
        # choice is explained above, and a user cannot act on the warning.
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"torch\.onnx")
        warnings.filterwarnings("ignore", message=r".*legacy TorchScript-based ONNX export")
        torch.onnx.export(policy.as_module(), (torch.zeros(1, *policy.observation_shape),),
                          buffer, dynamo=False, opset_version=OPSET_VERSION,
                          input_names=["observation"], output_names=["action"],
                          dynamic_axes={"observation": {0: "batch"}, "action": {0: "batch"}})
    model = onnx.load_from_string(buffer.getvalue())
    metadata = {"format": POLICY_FORMAT, "algo": policy.algo, "env_id": policy.env_id,
                "observation_shape": json.dumps(list(policy.observation_shape)),
                "squash": policy.squash, "action_low": json.dumps(policy.action_low.tolist()),
                "action_high": json.dumps(policy.action_high.tolist())}
    for key, value in metadata.items():
        model.metadata_props.add(key=key, value=value)
    onnx.checker.check_model(model, full_check=True)
    data = model.SerializeToString()
    session = onnxruntime.InferenceSession(data, providers=["CPUExecutionProvider"])
    exported = session.run(["action"], {"observation": check})[0]
    if (problem := _mismatch(policy, check, exported, tolerance)) is not None:
        raise ExportMismatchError(f"the ONNX export of {run_dir} was not written: {problem} "
                                  f"on {len(check)} observations")
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, data)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cce_deploy.export",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path, help="the training run holding policy.pt")
    parser.add_argument("path", type=Path, help="the .onnx file to write (or a folder)")
    args = parser.parse_args(argv)
    try:
        policy = load_policy(args.run_dir)
        written = export_onnx(args.run_dir, args.path)
    except (ImportError, ExportMismatchError, FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    except OSError as error:
        parser.error(f"cannot write {args.path}: {error.strerror or error}")
    print(f"wrote {written}: the {policy.algo} policy of {policy.env_id} ({policy.squash}), "
          f"whose actions onnxruntime reproduced on {CHECK_OBSERVATIONS} observations")
    return 0


if __name__ == "__main__":
    sys.exit(main())
