"""What every figure shares: the matplotlib backend, one stable style (colour, marker, line) per
solver, and saving in PNG, SVG or PDF at a chosen dpi (or as inline SVG text for the HTML report)."""

from __future__ import annotations

import io
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from lavp_bench.model.errors import LavpError
from lavp_bench.model.limits import MAX_FIGURE_PIXELS
from lavp_bench.model.outputs import atomic_output, printable

#: Figure formats ``--format`` offers.
FORMATS = ("png", "svg", "pdf")
#: Default resolution of raster output (PNG): publication quality.
DEFAULT_DPI = 200

#: Fixed colours of the solver families (Okabe-Ito and tab10 picks, colour-blind safe), so a
#: solver has the same colour in every figure of every report.
FAMILY_COLOURS = {
    "exact": "#000000", "ortools": "#0072B2", "dlaco": "#E69F00", "dqn": "#009E73", "random": "#999999",
    "ompl": "#CC79A7", "visibility": "#8C564B",
}
#: Colours for labels beyond the families (variants such as ``dlaco:paths=exact``): distinct
#: from the family colours and from each other.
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


def solver_styles(labels: Iterable[str]) -> dict[str, dict[str, Any]]:
    """``label -> {"color", "marker", "linestyle"}``: stable for a given label set, one colour per
    label. A family's plain label (``dlaco``) gets the family colour; other labels get the next free
    colour of :data:`EXTRA_COLOURS` in sorted order. Markers and line styles differ between labels
    too, so series that lie on top of each other stay distinguishable in print."""
    labels = sorted(set(labels), key=lambda s: (s != "exact", s))
    # each family's colour goes to its plain label (``dlaco``), else to its first label in sorted order
    owner: dict[str, str] = {}
    for label in sorted(labels, key=lambda s: (s != _family(s), s)):
        owner.setdefault(_family(label), label)
    used = {FAMILY_COLOURS[f] for f, lab in owner.items() if f in FAMILY_COLOURS}
    out: dict[str, dict[str, Any]] = {}
    extra = iter(c for c in EXTRA_COLOURS if c not in used)
    for i, label in enumerate(labels):
        fam = _family(label)
        colour = FAMILY_COLOURS.get(fam) if owner.get(fam) == label else None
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
