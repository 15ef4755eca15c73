"""Summary statistics and number formats shared by every report and benchmark."""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from typing import Any


def mean(xs: Sequence[float]) -> float | None:
    return statistics.fmean(xs) if xs else None


def solver_time(r: Mapping[str, Any]) -> float:
    """A run's solver time, ``prep_s + solve_s`` (the harness' overhead excluded; a missing part counts 0)."""
    return (r.get("prep_s") or 0.0) + (r.get("solve_s") or 0.0)


def fmt(v: float | None, digits: int = 3) -> str:
    return "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"


def fmt_s(v: float | None) -> str:
    """Seconds with 3 significant digits (0.00123, 1.23, 123)."""
    return "" if v is None else f"{v:.3g}"


def fmt_bytes(b: float) -> str:
    return f"{b / 2**30:.2f} GiB" if b >= 2**30 else f"{b / 2**20:.1f} MiB"


def growth_exponent(points: dict[float, float]) -> float | None:
    """Least-squares slope of ``log y`` on ``log x`` (``y ~ x^k``); None with fewer than 3 points."""
    pts = [(math.log(x), math.log(y)) for x, y in points.items() if x > 0 and y and y > 0]
    if len(pts) < 3:
        return None
    xs, ys = zip(*pts)
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    return None if sxx == 0 else sum((x - mx) * (y - my) for x, y in pts) / sxx


def per_step_factor(points: dict[int, float]) -> float | None:
    """``exp`` of the least-squares slope of ``log y`` on ``x``: the factor per unit of x (y ~ f^x)."""
    pts = [(float(x), math.log(y)) for x, y in points.items() if y and y > 0]
    if len(pts) < 2:
        return None
    xs, ys = zip(*pts)
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    return None if sxx == 0 else math.exp(sum((x - mx) * (y - my) for x, y in pts) / sxx)


def fmt_time(v: float | None, digits: int = 2) -> str:
    """Seconds with ``digits`` decimals, or milliseconds (``"3.12 ms"``) where the seconds would round to zero."""
    if v is not None and math.isfinite(v) and 0 < abs(v) < 0.5 * 10 ** -digits:
        return f"{v * 1e3:.3g} ms"
    return fmt(v, digits)
