"""What every paad-data figure shares: matplotlib (imported here lazily, so that
``import paad_data`` stays light), the house style, the colours and the writer.

Figures are ``matplotlib.figure.Figure`` objects on the Agg canvas, made without pyplot,
so they leave the caller's pyplot state and backend alone. They are drawn inside
``styled()``: matplotlib's current rcParams with ``STYLE`` on top. To restyle, edit
``STYLE`` (``STYLE.clear()`` leaves a style sheet of your own, set with
``matplotlib.style.use``, in charge), or take a figure from a ``*_figure`` function and
change it before ``save_figure``. The format of a file follows its suffix: PNG, PDF or SVG
(vector).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

from paad_data import names
from paad_data.errors import UsageError

if TYPE_CHECKING:
    from matplotlib.figure import Figure


class FigureFormat(StrEnum):
    """The file formats figures are written in (``--figure-format``)."""

    PNG = "png"
    PDF = "pdf"
    SVG = "svg"


# The Okabe-Ito colours: told apart with any colour vision, and in grey print.
BLUE = "#0072B2"
ORANGE = "#E69F00"
GREEN = "#009E73"
VERMILION = "#D55E00"
PURPLE = "#CC79A7"
SKY = "#56B4E9"
YELLOW = "#F0E442"
BLACK = "#000000"
GREY = "#7F7F7F"
CYCLE = (BLUE, VERMILION, GREEN, ORANGE, PURPLE, SKY, YELLOW, BLACK)

STYLE: dict[str, Any] = {
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.titleweight": "bold",
    "axes.labelsize": 9.0,
    "axes.grid": True,
    "grid.color": "#DDDDDD",
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.axisbelow": True,
    "legend.frameon": False,
    "legend.fontsize": 8.0,
    "lines.linewidth": 1.6,
    "pdf.fonttype": 42,  # TrueType in PDFs: text stays text, editable
    "svg.fonttype": "none",  # text as text in SVGs
    "svg.hashsalt": "paad-data",  # the same SVG for the same figure
}

# No dates or versions in the files: the same figure gives the same bytes.
_METADATA: dict[str, dict[str, Any]] = {
    FigureFormat.PNG: {"Software": None},
    FigureFormat.PDF: {"Creator": None, "Producer": None, "CreationDate": None},
    FigureFormat.SVG: {"Creator": None, "Date": None},
}


@contextmanager
def styled() -> Iterator[None]:
    """matplotlib's current rcParams with ``STYLE`` (and the colour cycle) on top."""
    import matplotlib as mpl
    from cycler import cycler

    params = {"axes.prop_cycle": cycler(color=list(CYCLE)), **STYLE}
    with mpl.rc_context(params):  # type: ignore[arg-type]
        yield


def new_figure(width_in: float, height_in: float) -> Figure:
    """An empty figure on the Agg canvas, laid out by matplotlib's constrained layout."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def figure_format(path: Path) -> FigureFormat:
    """The format a figure at ``path`` is written in, from its suffix."""
    suffix = path.suffix.lower().lstrip(".")
    try:
        return FigureFormat(suffix)
    except ValueError:
        raise UsageError(f"{path}: figures are written as "
                         f"{', '.join('.' + f.value for f in FigureFormat)}") from None


def check_format(fmt: FigureFormat | str) -> FigureFormat:
    """``fmt`` as a FigureFormat; a UsageError naming it if it is not one."""
    try:
        return FigureFormat(fmt)
    except ValueError:
        raise UsageError(f"figure format {fmt!r} is not one of "
                         f"{', '.join(f.value for f in FigureFormat)}") from None


def with_format(path: Path, fmt: FigureFormat | str) -> Path:
    """``path`` with the suffix of ``fmt`` (``pr_curve.png`` -> ``pr_curve.svg``)."""
    return path.with_suffix("." + check_format(fmt).value)


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix), whole or not at all."""
    path = Path(path)
    fmt = figure_format(path)
    tmp = path.with_name(f"{names.TMP_PREFIX}{path.name}")
    try:
        with styled():
            fig.savefig(tmp, format=fmt.value, metadata=_METADATA[fmt])
        tmp.replace(path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise UsageError(f"{path}: cannot write the figure ({err.strerror or err})") from err
    return path


def style_lanes(ax: Any, labels: list[str], end_s: float, *, pad: float,
                fontsize: float | None = None) -> None:
    """Horizontal lanes on one time axis (the replay timeline, the health picture): lane
    ``k`` at y = -k with its label, no y grid or spine, seconds from the start along x."""
    extra = {} if fontsize is None else {"fontsize": fontsize}
    ax.set_yticks([-float(k) for k in range(len(labels))], labels, **extra)
    ax.set_ylim(-len(labels) + pad, 1.0 - pad)
    ax.set_xlim(0.0, end_s)
    ax.set_xlabel("seconds from the recording's start")
    ax.grid(axis="y", visible=False)
    ax.spines["left"].set_visible(False)
    ax.tick_params(axis="y", length=0)

