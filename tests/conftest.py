"""Process-wide torch settings for every test, set explicitly rather than left to test order.

The scripts in ``algos/`` call ``torch.use_deterministic_algorithms(args.torch_deterministic)``
and ``torch.set_num_threads(args.threads)`` in ``main()`` (defaults: on, 1 thread) and never
undo them, so without this fixture a test that builds or trains a network in-process outside
``main()`` would run with whatever an earlier test left behind. Both settings change float
results: the thread count changes how MKL and ATen split a matmul or a reduction (and so the
rounding), and deterministic algorithms rule out nondeterministic kernels. Training tests
(e.g. the seeded-determinism and learning tests of ``tests/test_algos.py``) pass the same
values to ``Args`` as well, so their figures do not rest on this fixture alone.

What these settings do not fix is the CPU: MKL, oneDNN and ATen pick kernels by instruction
set (AVX2, AVX-512, ...), so one seed's trained policy differs between CPUs. No test asserts
one seed's learning outcome; see "Which tests depend on floating point" in
docs/development.md. The header line below says which kernels the run used, to compare a
failure across machines.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch

THREADS = 1  # the scripts' --threads default
DETERMINISTIC = True  # the scripts' --torch-deterministic default


def pytest_report_header(config: pytest.Config) -> str:
    return (f"torch {torch.__version__}: CPU capability "
            f"{torch.backends.cpu.get_cpu_capability()}, MKL "
            f"{'on' if torch.backends.mkl.is_available() else 'off'}; tests run with "
            f"{THREADS} thread(s), deterministic algorithms {'on' if DETERMINISTIC else 'off'}")


@pytest.fixture(autouse=True)
def torch_float_settings() -> Iterator[None]:
    """Every test starts with the scripts' default thread count and deterministic algorithms."""
    torch.set_num_threads(THREADS)
    torch.use_deterministic_algorithms(DETERMINISTIC)
    yield
