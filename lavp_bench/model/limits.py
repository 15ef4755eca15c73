"""The caps on what a user may ask for, in one place (the README's limits section lists them).

Each bounds memory or time that would otherwise grow with a number on the command line or in a
file, not with the answer: past a cap the suite stops with one message naming the option.
"""

from __future__ import annotations

#: Seeds per stochastic solver (``--seeds``, ``seeds`` in a sweep TOML).
MAX_SEEDS = 10_000
#: Per-run time limit in seconds (``--time-limit``, ``time_limit`` in a TOML, solvers'
#: ``time_limit=``/``budget=`` options): 30 days. Beyond it timers overflow (``OverflowError``).
MAX_TIME_LIMIT_S = 30 * 86400.0
#: Figure resolution (``--dpi``).
MAX_DPI = 1200
#: Pixels of one raster figure (width x height at the dpi): 100 Mpx, ~400 MB as RGBA.
MAX_FIGURE_PIXELS = 100_000_000
#: Instances drawn by a generator spec (``draw:...,count=K``) or ``generate --count``.
MAX_DRAWN_INSTANCES = 100_000
#: Runs one sweep plans (instances x solvers x seeds).
MAX_PLANNED_RUNS = 1_000_000
#: CPU threads or workers a solver option may ask for (``threads=``, ``workers=``), and worker
#: processes of a sweep (``--workers``).
MAX_THREADS = 256
#: Times a lost run is retried (``--retries``).
MAX_RETRIES = 100
#: Per-run memory limit in MiB (``--memory-limit``): 1 TiB.
MAX_MEMORY_MIB = 2.0**20
