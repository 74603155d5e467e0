"""The training scripts: REINFORCE, PPO and SAC with Confidence-Controlled Exploration.

One file per algorithm, CleanRL style (``Args``, ``make_env``, the agent, ``update()``, the
loop), run as ``python -m algos.ppo`` from the repository root or as ``python algos/ppo.py``;
in-process, ``algos.ppo.main(algos.ppo.Args(...))`` returns the run's summary. What the
three share lives in :mod:`cce_experiments.training`; the pages: docs/scripts/*.md.
"""
