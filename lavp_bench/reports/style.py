"""What every figure shares: the matplotlib backend, one stable style (colour, marker, line) per
solver, and saving in PNG, SVG or PDF at a chosen dpi (or as inline SVG text for the HTML report)."""

from __future__ import annotations

import io
import zlib
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path
from typing import Any

from lavp_bench.model.errors import LavpError, SolverSpecError
from lavp_bench.model.limits import MAX_FIGURE_PIXELS
from lavp_bench.model.outputs import atomic_output, printable
from lavp_bench.model.solver import Solver, get_solver_class

#: Figure formats ``--format`` offers.
FORMATS = ("png", "svg", "pdf")
#: Default resolution of raster output (PNG): publication quality.
DEFAULT_DPI = 200

#: Colours for labels beyond the families' own (``Solver.colour``; variants such as
#: ``dlaco:paths=exact``): distinct from the family colours and from each other.
EXTRA_COLOURS = ("#D62728", "#9467BD", "#17BECF", "#BCBD22", "#56B4E9", "#393B79", "#637939", "#8C6D31", "#843C39",
                 "#E377C2", "#7F7F7F", "#2CA02C", "#FF7F0E", "#1F77B4", "#D55E00", "#F0E442")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h", "*", "p")
LINESTYLES = ("-", "--", "-.", ":")


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"svg.fonttype": "none", "pdf.fonttype": 42})  # text stays text (SVG) / TrueType (PDF)
    return plt


def _family(label: str) -> str:
    return label.split(":", 1)[0].split(" ", 1)[0]


@lru_cache(maxsize=None)
def _solver_class(family: str) -> type[Solver] | None:
    try:
        return get_solver_class(family)
    except SolverSpecError:  # a label of no installed solver (a plug-in's old runs): no own colour
        return None


def family_colour(family: str) -> str | None:
    """The colour a solver family declares (``Solver.colour``), or None."""
    cls = _solver_class(family)
    return cls.colour if cls is not None else None


def marks_optimum(label: str) -> bool:
    """Whether ``label`` is the plain label of a solver whose runs are the optimum (``Solver.marks_optimum``)."""
    cls = _solver_class(label) if label == _family(label) and ":" not in label else None
    return cls is not None and cls.marks_optimum


def label_order(labels: Iterable[str]) -> list[str]:
    """Labels sorted for legends and tables: the optimum's plain label first, then by name."""
    return sorted(labels, key=lambda s: (not marks_optimum(s), s))


def solver_styles(labels: Iterable[str]) -> dict[str, dict[str, Any]]:
    """``label -> {"color", "marker", "linestyle"}``: stable for a given label set, one colour per
    label. A family's plain label (``dlaco``) gets the family colour; other labels get the next free
    colour of :data:`EXTRA_COLOURS` in sorted order. Markers and line styles differ between labels
    too, so series that lie on top of each other stay distinguishable in print."""
    labels = label_order(set(labels))
    # each family's colour goes to its plain label (``dlaco``), else to its first label in sorted order
    owner: dict[str, str] = {}
    for label in sorted(labels, key=lambda s: (s != _family(s), s)):
        owner.setdefault(_family(label), label)
    used = {c for c in map(family_colour, owner) if c is not None}
    out: dict[str, dict[str, Any]] = {}
    extra = iter(c for c in EXTRA_COLOURS if c not in used)
    for i, label in enumerate(labels):
        fam = _family(label)
        colour = family_colour(fam) if owner.get(fam) == label else None
        if colour is None:
            colour = next(extra, None) or EXTRA_COLOURS[zlib.crc32(label.encode()) % len(EXTRA_COLOURS)]
        out[label] = {"color": colour, "marker": MARKERS[i % len(MARKERS)],
                      "linestyle": LINESTYLES[(i // len(MARKERS)) % len(LINESTYLES)]}
    return out


def style_for(styles: dict[str, dict[str, Any]] | None, label: str) -> dict[str, Any]:
    """The style of ``label`` (computed alone if the map lacks it)."""
    if styles and label in styles:
        return styles[label]
    return solver_styles([label])[label]


def legend_outside(ax, n: int, *, title: str | None = None) -> None:
    """A legend beside the axes (right), never over the data; two columns past 14 entries."""
    if n:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False, ncol=1 if n <= 14 else 2,
                  title=title, title_fontsize=7, borderaxespad=0.0)


def output_path(path: str | Path, fmt: str | None) -> Path:
    """``path`` with the suffix of ``fmt`` (png, svg or pdf); without ``fmt``, its own suffix decides."""
    path = Path(path)
    if fmt is None:
        return path if path.suffix.lstrip(".") in FORMATS else path.with_suffix(".png")
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: choose {', '.join(FORMATS)}")
    return path.with_suffix("." + fmt)


def save(fig, path: str | Path, *, fmt: str | None = None, dpi: int | None = None) -> Path:
    """Save and close ``fig``; the format comes from ``fmt`` or the file's suffix (PNG by default)."""
    path = output_path(path, fmt)
    fig.tight_layout()
    w, h = fig.get_size_inches()
    pixels = w * h * (dpi or DEFAULT_DPI) ** 2
    if path.suffix == ".png" and pixels > MAX_FIGURE_PIXELS:
        pyplot().close(fig)
        raise LavpError(f"{printable(path)}: {w:.0f}x{h:.0f} in at {dpi or DEFAULT_DPI} dpi is {pixels / 1e6:,.0f} Mpx, "
                        f"more than the {MAX_FIGURE_PIXELS / 1e6:,.0f} Mpx drawn at most: lower --dpi")
    try:
        with atomic_output(path, what="figure") as tmp:
            fig.savefig(tmp, dpi=dpi or DEFAULT_DPI, format=path.suffix.lstrip("."), bbox_inches="tight",
                        metadata={"Date": None} if path.suffix == ".svg" else None)
    finally:
        pyplot().close(fig)
    return path


def svg_text(fig) -> str:
    """``fig`` as inline SVG markup (no XML prolog), closing it."""
    buf = io.StringIO()
    fig.tight_layout()
    fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None})
    pyplot().close(fig)
    text = buf.getvalue()
    text = text[text.index("<svg"):]
    a, b = text.find("<metadata>"), text.find("</metadata>")
    return text[:a] + text[b + len("</metadata>"):] if 0 <= a < b else text
