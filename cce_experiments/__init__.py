"""The experiment pipeline of the CCE replication: run formats, the paper's settings, the grid,
run records, statistics, verdicts, tables, figures and the results page.

Layering (``docs/ARCHITECTURE.md``; ``tests/test_imports.py`` checks it): this package may
import :mod:`cce_wrappers` and :mod:`cce_envs`, never ``algos/``, ``examples/`` or
``benchmarks/`` (the scripts on top, which import it). The grid runs the training scripts of
``algos/`` and ``examples/evaluate.py`` as subprocesses, by path: it needs the repository
checkout (an editable install, ``pip install -e ".[experiments]"``), which :data:`ROOT` is.

========================= ===================================================================
module                    holds
========================= ===================================================================
:mod:`.formats`           every file a run leaves: ``summary.json``, ``policy.pt`` +
                          ``args.json``, ``eval.json``, ``run.json``, ``done``, ``error.txt``,
                          ``grid.json`` (one writer and one reader each; each reader
                          checks every field it returns)
:mod:`.paper`             the paper's settings (k0, alpha, T, E, learning rates, network,
                          PointMaze, the headline table), each written once
:mod:`.plan`              the grid's plan: learners, methods, cells, profiles, the runs
                          they make, and what a finished run's files must say
:mod:`.grid`              running the plan: local processes or Ray, one grid per results
                          folder (its lock), the grid log
:mod:`.suite`             the learning suite (sparse goal envs, CleanRL side by side)
:mod:`.records`           what the report knows of a finished run, grouped into cells
:mod:`.stats`             IQM, bootstrap intervals, comparisons, Holm's correction
:mod:`.verdicts`          the paper's claims and the verdict on each
:mod:`.summary`           the results' first screen: CCE against each baseline, the Holm
                          families, the conclusions, the README's results table
:mod:`.tables`            the markdown tables of the results pages
:mod:`.figures`           the results figures (matplotlib, Agg)
:mod:`.page`              ``docs/results.md``, ``results-details.md``, ``results.json``
:mod:`.scripted`          scripted Husky policies (what the paper's reward pays)
:mod:`.speed`             what the speed benchmarks share (timed child processes)
========================= ===================================================================
"""

from pathlib import Path

#: The repository checkout: the scripts the grid runs, ``results/`` and ``docs/`` are in it.
ROOT = Path(__file__).resolve().parent.parent

__all__ = ["ROOT"]
