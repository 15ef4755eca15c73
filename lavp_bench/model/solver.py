"""The solver protocol, solver specs (``name:key=value,...``) and the entry-point registry.

A solver is a subclass of :class:`Solver` with a ``name``, an ``Options`` dataclass (each field's
``metadata["help"]`` documents it) and a ``solve`` method that returns a full walk. Solvers never
report their own distance as the result: the harness replays the walk through the route check.

Built-in solvers register under the entry-point group ``lavp_bench.solvers`` in ``pyproject.toml``;
a third-party package adds one the same way::

    [project.entry-points."lavp_bench.solvers"]
    mysolver = "my_package.module:MySolver"

A solver that needs a package outside the core install declares it (``requires``: import names;
``extra``: the extra that installs them) and imports it inside its functions, so that listing it
(``lavp-bench solvers``: entry-point metadata and class-level options) never imports it, and a run
without it is one ``skipped`` row whose reason is the install command (:meth:`Solver.skip`).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any, ClassVar

from lavp_bench.model.errors import LavpError, SolverSpecError
from lavp_bench.model.limits import MAX_THREADS, MAX_TIME_LIMIT_S
from lavp_bench.model.outputs import printable
from lavp_bench.model.reading import check_model_file

if TYPE_CHECKING:  # annotations only: the registry and the parsers import no numpy
    from lavp_bench.model.instance import Instance

ENTRY_POINT_GROUP = "lavp_bench.solvers"

#: Statuses a solver may claim itself; the harness adds ``invalid``, ``error`` and ``timeout``.
SOLVER_STATUSES = ("ok", "incomplete", "skipped")


@dataclass
class SolverOutput:
    """What one solver run returns.

    ``walk`` is the full walk from IS to CP: ``(x, y)`` cells on grid instances, node indices on
    cost-matrix instances, ``(x, y)`` float points when ``continuous``. ``prep_s`` is preparation
    (distance matrix, training), ``solve_s`` the solve/query part (paper Table II's split).
    """

    walk: list[Any] | None
    status: str = "ok"
    message: str = ""
    prep_s: float = 0.0
    solve_s: float = 0.0
    claimed_distance: float | None = None
    bound: float | None = None  # a proven lower bound on the optimum, if the solver has one
    proven_optimal: bool = False  # the solver proved its walk optimal (exact DP, CP-SAT OPTIMAL)
    continuous: bool = False  # walk is a polyline in continuous 2D space, not grid cells
    #: Explicit stops ``[[walk index, spot index], ...]`` (spot 1..N boards user n, N+1..2N drops off),
    #: needed on instances with a ``capacity`` (DESIGN section 1, :func:`lavp_bench.model.route.check_route`)
    stops: list[tuple[int, int]] | None = None
    stats: dict[str, Any] = field(default_factory=dict)  # JSON-able extras (layer times, curves)

    def __post_init__(self) -> None:
        if self.status not in SOLVER_STATUSES:
            raise ValueError(f"status must be one of {SOLVER_STATUSES}, got {self.status!r}")
        if self.status == "ok" and self.walk is None:
            raise ValueError("an 'ok' output needs a walk")


class Solver(ABC):
    """Base class of every solver. Subclasses set the class variables and implement :meth:`solve`.

    Everything the harness, the experiments, the reports and the regression sweep need to know
    about a solver is declared here, with a default, so a plug-in gets all of it:

    - what it applies to: ``needs_grid``, ``seats`` and :meth:`skip` (``applies_to`` asks all three);
    - its warm-up: ``warmup`` (options of one or more cheap runs on a tiny instance, or None: import only);
    - its display label from its options: :meth:`label`;
    - its regression: ``regression_specs`` (the options it runs with in the project's regression
      sweep) and ``regression_tolerance`` (how far its distances may rise against the baseline);
    - its look in figures: ``colour`` (its plain label's colour) and ``marks_optimum`` (its plain
      runs are the optimum: listed first, drawn dashed).
    """

    name: ClassVar[str]
    description: ClassVar[str] = ""
    deterministic: ClassVar[bool] = False  # runs once per instance whatever --seeds says
    #: Skipped (with the reason, in the row and by ``check-solver``) on cost-matrix instances. False by
    #: default: a solver built on the path layer (:func:`lavp_bench.algorithms.paths.shortest_paths`)
    #: runs on both; one that reads ``instance.blocked`` or returns cells must declare True.
    needs_grid: ClassVar[bool] = False
    #: Honours an instance's ``capacity`` (returns explicit stops, never seats more than K); False:
    #: skipped on capacity instances with the reason, until the solver opts in.
    seats: ClassVar[bool] = False
    #: Why a solver without ``seats`` cannot honour a capacity, said in its ``skipped`` rows ("": no reason given).
    no_seats_why: ClassVar[str] = ""
    reference: ClassVar[bool] = False  # its runs define the optimum / best-known value of an instance
    resources: ClassVar[dict[str, float]] = {"num_cpus": 1}  # what one run needs (Ray task options)
    #: Options (``key=value,...``; "" = the defaults) of a cheap run on a tiny grid instance that
    #: touches the same kernels as a real run, or a tuple of several such (each solved in turn),
    #: solved once per worker before it reports ready so compilation and lazy imports are never
    #: timed; None: the worker only imports the solver.
    warmup: ClassVar[str | tuple[str, ...] | None] = None
    #: Options of each run of this solver in the regression sweep (``results/baseline/sweep.sh``);
    #: empty: not part of the regression.
    regression_specs: ClassVar[tuple[str, ...]] = ()
    #: How far its checked distance may rise above the baseline value in ``lavp-bench check``
    #: (``2%``, ``0.5``, ``2%+0.5``, ``exact``; see :func:`lavp_bench.reports.regression.parse_tolerance`).
    regression_tolerance: ClassVar[str] = "exact"
    #: Colour (``#rrggbb``) of its plain label in every figure; None: a free colour.
    colour: ClassVar[str | None] = None
    #: Its plain runs are the optimum of what they solve: first in legends and tables, dashed in Fig. 7.
    marks_optimum: ClassVar[bool] = False
    #: Top-level modules every run imports beyond the core install (``("torch",)``); a run where one
    #: is missing is ``skipped`` with the command that installs it (:meth:`skip`, :meth:`install_hint`).
    requires: ClassVar[tuple[str, ...]] = ()
    #: Modules that widen what it does (module -> what they add); runs without them do less
    #: (``exact`` without ``pyscipopt``: the DP only), and ``lavp-bench solvers`` says so.
    optional: ClassVar[dict[str, str]] = {}
    #: The extra of ``dist`` that installs each module of ``requires`` / ``optional``
    #: (``{"torch": "learned"}``: ``pip install 'lavp-bench[learned]'``); a module not named here is
    #: installed by its own name.
    extras: ClassVar[dict[str, str]] = {}
    #: The distribution those extras belong to (a plug-in names its own).
    dist: ClassVar[str] = "lavp-bench"

    @dataclass
    class Options:
        """No options."""

    def __init__(self, **options: Any) -> None:
        self.options = self.Options(**options)

    @classmethod
    def missing(cls, modules: Sequence[str] | None = None) -> list[str]:
        """The modules of ``modules`` (default: ``requires``) that cannot be imported here (found
        without importing them)."""
        return [m for m in (cls.requires if modules is None else modules) if not module_available(m)]

    @classmethod
    def warmup_options(cls) -> tuple[str, ...]:
        """The options of each warm-up run, in order (``warmup`` as a tuple; none: import only)."""
        w = cls.warmup
        return () if w is None else (w,) if isinstance(w, str) else tuple(w)

    @classmethod
    def install_hint(cls, modules: Sequence[str]) -> str:
        """The command that installs ``modules``: ``pip install 'lavp-bench[learned]'`` by their extras."""
        extras = sorted({cls.extras[m] for m in modules if m in cls.extras})
        plain = [m for m in modules if m not in cls.extras]
        return "; ".join(([f"pip install '{cls.dist}[{','.join(extras)}]'"] if extras else [])
                         + ([f"pip install {' '.join(plain)}"] if plain else []))

    def skip(self, instance: Instance) -> str | None:
        """Why this solver does not apply to ``instance`` (recorded as ``skipped``), or None."""
        missing = self.missing()
        if missing:
            return f"{self.name} needs {', '.join(missing)} (not installed): {self.install_hint(missing)}"
        if self.needs_grid and not instance.is_grid:
            return f"{self.name} needs a grid instance; {instance.name} is a cost matrix"
        if instance.capacity is not None and not self.seats:
            why = f" ({self.no_seats_why})" if self.no_seats_why else ""
            return f"{self.name} does not support seats{why}; {instance.name} has capacity {instance.capacity}"
        return None

    def applies_to(self, instance: Instance) -> bool:
        """Whether this solver runs on ``instance`` (else its run is recorded as ``skipped``)."""
        return self.skip(instance) is None

    @classmethod
    def label(cls, params: str) -> str:
        """A readable name of the configuration with ``params`` (canonical ``key=value,...``, as in the
        runs' ``params`` column) for the experiments' tables: ``name`` or ``name:params`` by default."""
        return f"{cls.name}:{params}" if params else cls.name

    @classmethod
    def options_of(cls, params: str) -> Any:
        """The ``Options`` instance that ``params`` (``key=value,...``) stands for."""
        return cls.Options(**dict(_parse_params(cls, cls.name, params, params, check_files=False)))

    @abstractmethod
    def solve(self, instance: Instance, *, seed: int, time_limit: float | None = None) -> SolverOutput:
        """Solve ``instance``; ``time_limit`` (seconds) is a soft budget the harness also enforces."""


# ------------------------------------------------------------------------------------------ specs


@dataclass(frozen=True)
class SolverSpec:
    """A parsed solver spec: solver name plus the options the user gave (typed, defaults dropped)."""

    name: str
    params: tuple[tuple[str, Any], ...] = ()

    @property
    def params_str(self) -> str:
        """Canonical ``key=value,...`` (sorted; the runs' ``params`` column)."""
        return ",".join(f"{k}={_fmt(v)}" for k, v in self.params)

    def __str__(self) -> str:
        return f"{self.name}:{self.params_str}" if self.params else self.name

    def build(self) -> Solver:
        """Instantiate the solver with these options."""
        return get_solver_class(self.name)(**dict(self.params))


def _fmt(v: Any) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else str(v)


def parse_spec(text: str) -> SolverSpec:
    """Parse ``name`` or ``name:key=value,key=value`` against the solver's ``Options``."""
    name, _, rest = text.strip().partition(":")
    cls = get_solver_class(name)
    return SolverSpec(name, _parse_params(cls, name, rest, text))


def _parse_params(cls: type[Solver], name: str, rest: str, text: str, *,
                  check_files: bool = True) -> tuple[tuple[str, Any], ...]:
    """The typed options of ``rest`` (``key=value,...``) that differ from the defaults, sorted
    (``check_files``: a ``model=`` file must be readable now; not for stored runs' labels)."""
    fields = {f.name: f for f in dataclasses.fields(cls.Options)}
    hints = typing.get_type_hints(cls.Options)
    defaults = cls.Options()
    params: dict[str, Any] = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, raw = item.partition("=")
        key = key.strip()
        if not eq:
            raise SolverSpecError(f"solver spec {text!r}: option {key!r} needs a value (key=value)")
        if key in params:
            raise SolverSpecError(f"solver spec {text!r}: option {key!r} given twice")
        if key not in fields:
            raise SolverSpecError(f"solver {name!r} has no option {key!r} (options: {', '.join(fields) or 'none'})")
        params[key] = _convert(raw.strip(), hints[key], f"solver {name!r} option {key!r}")
        _check_common(key, params[key], f"solver {name!r} option {key!r}", check_files=check_files)
    try:
        cls.Options(**params)  # let the Options dataclass validate value ranges itself
    except (ValueError, TypeError, LavpError) as e:
        raise SolverSpecError(f"solver spec {printable(text)!r}: {printable(e)}") from None
    return tuple(sorted((k, v) for k, v in params.items() if v != getattr(defaults, k)))


def _check_common(key: str, value: Any, what: str, *, check_files: bool = True) -> None:
    """The checks every solver's options share, by option name: seconds (``time_limit``,
    ``budget``) at most :data:`MAX_TIME_LIMIT_S`, ``threads`` / ``workers`` at most
    :data:`MAX_THREADS`, a ``model`` file readable and of ``torch.save``'s kind."""
    if isinstance(value, bool) or value is None:
        return
    if (key.endswith("time_limit") or key == "budget") and isinstance(value, (int, float)) \
            and value > MAX_TIME_LIMIT_S:
        raise SolverSpecError(f"{what}: at most {MAX_TIME_LIMIT_S:,.0f} s, got {value:g}")
    if key in ("threads", "workers") and isinstance(value, int) and value > MAX_THREADS:
        raise SolverSpecError(f"{what}: at most {MAX_THREADS}, got {value:,}")
    if check_files and key == "model" and isinstance(value, str) and value:
        try:
            check_model_file(value, what=f"{key}= model file")
        except LavpError as e:
            raise SolverSpecError(f"{what}: {printable(e)}") from None


def _convert(raw: str, hint: Any, what: str) -> Any:
    """Convert ``raw`` to the option's annotated type (int, float, bool, str, Literal, unions)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Literal:
        for a in args:
            if str(a) == raw or _fmt(a) == raw:
                return a
        raise SolverSpecError(f"{what}: {raw!r} is not one of {', '.join(map(_fmt, args))}")
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        for a in args:  # a choice spelled "none" (dqn's shaping=none) is that choice, not None (the default)
            if typing.get_origin(a) is typing.Literal and any(str(v) == raw for v in typing.get_args(a)):
                return _convert(raw, a, what)
        if raw.lower() in ("none", "null") and type(None) in args:
            return None
        errors = []
        for a in (a for a in args if a is not type(None)):
            try:
                return _convert(raw, a, what)
            except SolverSpecError as e:
                errors.append(str(e))
        raise SolverSpecError(errors[-1] if errors else f"{what}: bad value {raw!r}")
    try:
        if hint is bool:
            if raw.lower() in ("true", "1", "yes", "on"):
                return True
            if raw.lower() in ("false", "0", "no", "off"):
                return False
            raise ValueError
        if hint is float:
            value = float(raw)
            if not math.isfinite(value):  # NaN passes every range check in an Options __post_init__
                raise SolverSpecError(f"{what}: must be a finite number, got {raw!r}")
            return value
        if hint in (int, str):
            return hint(raw)
    except ValueError:
        raise SolverSpecError(f"{what}: expected {hint.__name__}, got {raw!r}") from None
    raise SolverSpecError(f"{what}: unsupported option type {hint!r}")


def describe_options(cls: type[Solver]) -> list[tuple[str, str, Any, str]]:
    """``(name, type, default, help)`` for each option of a solver class (for ``lavp-bench solvers``)."""
    hints = typing.get_type_hints(cls.Options)
    defaults = cls.Options()
    out = []
    for f in dataclasses.fields(cls.Options):
        out.append((f.name, _type_name(hints[f.name]), getattr(defaults, f.name), f.metadata.get("help", "")))
    return out


def _type_name(hint: Any) -> str:
    """``int``, ``rrtstar|prmstar`` (Literal), ``int|auto`` (unions), ``float|none``."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) is typing.Literal:
        return "|".join(map(_fmt, args))
    if args:  # each choice once: Literal["none", ...] | None spells "none" twice otherwise
        return "|".join(dict.fromkeys("|".join("none" if a is type(None) else _type_name(a) for a in args).split("|")))
    return getattr(hint, "__name__", str(hint))


def module_available(name: str) -> bool:
    """Whether top-level module ``name`` can be imported here, without importing it (a finder that
    refuses it, or a broken parent package, counts as missing)."""
    try:
        return find_spec(name) is not None
    except (ImportError, ValueError):
        return False


# --------------------------------------------------------------------------------------- registry

_REGISTRY: dict[str, type[Solver]] = {}


def register(cls: type[Solver]) -> type[Solver]:
    """Register a solver class in this process (entry points are the normal way; this serves tests)."""
    _REGISTRY[cls.name] = cls
    return cls


@contextmanager
def registered(*classes: type[Solver]) -> Iterator[None]:
    """Register solver classes for the duration of a ``with`` block (tests, notebooks)."""
    saved = dict(_REGISTRY)
    for cls in classes:
        register(cls)
    try:
        yield
    finally:
        _REGISTRY.clear()
        _REGISTRY.update(saved)


def _entry_points() -> dict[str, Any]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def solver_names() -> list[str]:
    """Names of all available solvers (entry points plus in-process registrations), sorted."""
    return sorted(set(_entry_points()) | set(_REGISTRY))


def regression_specs() -> list[str]:
    """The specs of the regression sweep: every registered solver's ``regression_specs``, by name."""
    out = []
    for name in solver_names():
        cls = get_solver_class(name)
        out += [f"{name}:{o}" if o else name for o in cls.regression_specs]
    return out


def solver_module(spec: str) -> str | None:
    """The module that defines the solver of ``spec`` (``name[:options]``), without importing it (its
    entry point's, or a registered class's); None for an unknown name."""
    name = spec.partition(":")[0].strip()
    if name in _REGISTRY:
        return _REGISTRY[name].__module__
    ep = _entry_points().get(name)
    return ep.module if ep is not None else None


def get_solver_class(name: str) -> type[Solver]:
    """The solver class registered under ``name``; loads its entry point lazily."""
    if name in _REGISTRY:
        return _REGISTRY[name]
    ep = _entry_points().get(name)
    if ep is None:
        raise SolverSpecError(f"unknown solver {name!r} (available: {', '.join(solver_names())})")
    try:
        cls = ep.load()
    except ModuleNotFoundError as e:  # a plug-in that imports an optional package at module level
        extra = f"pip install '{ep.dist.name}[{ep.extras[0]}]'" if ep.extras and ep.dist else f"pip install {e.name}"
        raise SolverSpecError(f"solver {name!r} ({ep.value}) cannot be loaded: {e.name} is not installed "
                              f"({extra})") from None
    except Exception as e:  # a renamed class, a broken plug-in
        raise SolverSpecError(f"solver {name!r} ({ep.value}) cannot be loaded: {type(e).__name__}: {e}") from None
    if not (isinstance(cls, type) and issubclass(cls, Solver)):
        raise SolverSpecError(f"entry point {name!r} ({ep.value}) is not a lavp_bench Solver subclass")
    _REGISTRY[name] = cls
    return cls
