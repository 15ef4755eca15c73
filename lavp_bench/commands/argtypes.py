"""argparse ``type=`` functions for numeric flags: each refuses NaN, infinities and out-of-range
values with a message naming the flag (argparse prefixes ``argument --flag:``) and exit code 2,
so no flag silently turns a limit off (``--time-limit nan``) or plans nothing (``--seeds 0``)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from lavp_bench.model.limits import MAX_DPI, MAX_MEMORY_MIB, MAX_RETRIES, MAX_SEEDS, MAX_THREADS, MAX_TIME_LIMIT_S


def integer(minimum: int, maximum: int | None = None) -> Callable[[str], int]:
    """An integer ``>= minimum`` (and ``<= maximum``)."""

    def parse(text: str) -> int:
        try:
            if len(text) > 40:  # int() of a 100,000-digit string is slow and means nothing here
                raise ValueError
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum:,}, got {value:,}")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def number(minimum: float = 0.0, *, exclusive: bool = True, maximum: float | None = None,
           maximum_exclusive: bool = False) -> Callable[[str], float]:
    """A finite float above ``minimum`` (or at least it, if not ``exclusive``), at most ``maximum``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text[:40]!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        if value < minimum or (exclusive and value == minimum):
            raise argparse.ArgumentTypeError(f"must be {'>' if exclusive else '>='} {minimum:g}, got {text!r}")
        if maximum is not None and (value > maximum or (maximum_exclusive and value == maximum)):
            raise argparse.ArgumentTypeError(f"must be {'<' if maximum_exclusive else '<='} {maximum:g}, got {text!r}")
        return value

    parse.__name__ = "number"
    return parse


#: The common cases.
positive_int = integer(1)
non_negative_int = integer(0)
positive_number = number(0.0)
#: ``--dpi``: a figure's resolution (the pixel count of a whole figure is capped too: style.save).
dpi = integer(1, MAX_DPI)
#: ``--seeds``: seeds 0..K-1 per stochastic solver.
seed_count = integer(1, MAX_SEEDS)
#: ``--time-limit``: seconds per run.
time_limit = number(0.0, maximum=MAX_TIME_LIMIT_S)
#: ``--workers``: worker processes (0: in process).
worker_count = integer(0, MAX_THREADS)
#: ``--retries``: tries of a run whose worker was lost.
retry_count = integer(0, MAX_RETRIES)
#: ``--memory-limit``: MiB per run.
memory_mib = number(0.0, maximum=MAX_MEMORY_MIB)
