"""The experiment pipeline of the CCE replication: run formats, the paper's settings, the grid,
run records, statistics, verdicts, tables, figures and the results page.

Layering (``docs/architecture.md``; ``tests/test_imports.py`` checks it): this package may
import :mod:`cce_wrappers`, :mod:`cce_envs` and :mod:`cce_deploy`, never ``algos/``,
``examples/`` or ``benchmarks/`` (the scripts on top, which import it). The grid runs the
training scripts of ``algos/`` and ``examples/evaluate.py`` as subprocesses, by path: it
needs the repository checkout (an editable install, ``pip install -e ".[experiments]"``),
which :data:`ROOT` is.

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
:mod:`.beyond`            the round beyond the paper: its registered comparisons and
                          ``docs/beyond-the-paper.md``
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
:mod:`.training`          what the training scripts of ``algos/`` share (their flags, the
                          checks before any work, the loop's machinery); imported by
                          those scripts only, it needs the ``algos`` extra
========================= ===================================================================
"""

from pathlib import Path

#: The repository checkout: the scripts the grid runs, ``results/`` and ``docs/`` are in it.
ROOT = Path(__file__).resolve().parent.parent

__all__ = ["ROOT"]
