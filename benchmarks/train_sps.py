"""Training speed (samples per second) of algos/reinforce.py, ppo.py and sac.py.

Every algorithm runs in fixed-trajectory mode, in-process, on one env and one torch thread:

- ``cce/HuskyEven-v0`` with the paper's network and learning rates, K = 300;
- ``Pendulum-v1`` with CleanRL's settings: PPO exactly as ``ppo_continuous_action.py``
  (64-64 tanh, 2048-step rollouts, minibatches of 64, 10 epochs, lr 3e-4 annealed, observation
  and reward normalisation; T = 2048 so that one rollout is 2048 steps of one episode, since
  our rollouts never span episodes), SAC as ``sac_continuous_action.py`` (256-256 ReLU,
  batch 256, one gradient step per sample, q-lr 1e-3, replay of the whole run), REINFORCE
  with PPO's 64-64 tanh network and one update per 200-step episode.

SPS is the scripts' own figure: samples over the wall-clock time of the training loop (as
CleanRL's ``charts/SPS``; interpreter start-up and imports excluded). The scripts are
imported (``algos.ppo``) and their ``main(Args(...))`` called; ``benchmarks/ppo_speed.py`` and
``benchmarks/sac_speed.py`` compare with CleanRL's own scripts.

Usage: ``python benchmarks/train_sps.py [--algos ppo sac] [--envs pendulum] [--json out.json]``
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import platform
import tempfile
from pathlib import Path
from types import ModuleType
from typing import Any

import algos.ppo
import algos.reinforce
import algos.sac
from cce_experiments import paper

SCRIPTS: dict[str, ModuleType] = {"reinforce": algos.reinforce, "ppo": algos.ppo,
                                  "sac": algos.sac}

PENDULUM_PPO = {  # CleanRL ppo_continuous_action.py defaults, one env
    "hidden_sizes": (64, 64), "activation": "tanh", "learning_rate": 3e-4, "anneal_lr": True,
    "fixed_length": 2048, "max_episode_steps": 2048, "minibatch_size": 64,
    "update_epochs": 10, "normalize_obs": True, "normalize_reward": True, "total_episodes": 5,
    "clip_vloss": True, "norm_adv": "minibatch", "skip_no_signal": False,
    "policy_std": "parameter", "init_log_std": 0.0,
}
# The paper's network and learning rates (examples/reproduce.py passes the same flags).
HUSKY_PAPER = {"env_id": "cce/HuskyEven-v0", "hidden_sizes": paper.NETWORK,
               "activation": paper.ACTIVATION}
PENDULUM_SAC = {  # CleanRL sac_continuous_action.py defaults (but no 5000-step warm-up)
    "hidden_sizes": (256, 256), "activation": "relu", "learning_rate": 3e-4, "q_lr": 1e-3,
    "batch_size": 256, "utd_ratio": 1.0, "buffer_trajectories": 0, "fixed_length": 200,
    "max_episode_steps": 200, "total_episodes": 10,
}
PENDULUM_REINFORCE = {"hidden_sizes": (64, 64), "activation": "tanh", "fixed_length": 200,
                      "max_episode_steps": 200, "total_episodes": 50}
CASES: dict[str, dict[str, dict[str, Any]]] = {
    "husky": {
        "reinforce": {**HUSKY_PAPER, "learning_rate": paper.LEARNING_RATE["reinforce"],
                      "total_episodes": 10},
        "ppo": {**HUSKY_PAPER, "learning_rate": paper.LEARNING_RATE["ppo"], "total_episodes": 10},
        "sac": {**HUSKY_PAPER, "batch_size": 256, "q_lr": 3e-4, "total_episodes": 3},
    },
    "pendulum": {
        "reinforce": {"env_id": "Pendulum-v1", **PENDULUM_REINFORCE},
        "ppo": {"env_id": "Pendulum-v1", **PENDULUM_PPO},
        "sac": {"env_id": "Pendulum-v1", **PENDULUM_SAC},
    },
}


def measure(name: str, env: str, settings: dict[str, Any], output_dir: str) -> dict[str, Any]:
    module = SCRIPTS[name]
    args = module.Args(**{"trajectory": "fixed", "fixed_length": 300, "progress": False,
                          "output_dir": output_dir, "run_name": f"{name}-{env}", **settings})
    with contextlib.redirect_stdout(io.StringIO()):
        summary = module.main(args)
    return {"algo": name, "env_id": summary["env_id"], "samples": summary["samples_used"],
            "seconds": round(summary["wall_time_s"], 2), "sps": round(summary["sps"])}


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=["reinforce", "ppo", "sac"],
                        choices=["reinforce", "ppo", "sac"])
    parser.add_argument("--envs", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--json", type=Path, help="also write the results to this file")
    options = parser.parse_args(argv)
    results = []
    print(f"{'algo':<10} {'env':<18} {'samples':>8} {'seconds':>8} {'SPS':>7}")
    with tempfile.TemporaryDirectory() as output_dir:
        for env in options.envs:
            for name in options.algos:
                result = measure(name, env, CASES[env][name], output_dir)
                results.append(result)
                print(f"{name:<10} {result['env_id']:<18} {result['samples']:>8} "
                      f"{result['seconds']:>8.2f} {result['sps']:>7}", flush=True)
    if options.json:
        options.json.write_text(json.dumps({"python": platform.python_version(),
                                            "results": results}, indent=1) + "\n")
    return results


if __name__ == "__main__":
    main()
