"""The figures' canvas: the matplotlib style (Agg backend), atomic PNG + SVG saving, and the
dataset parts a figure reads. Shared by :mod:`pipeline.viz.figures`, :mod:`~pipeline.viz.payload_map`,
:mod:`~pipeline.viz.pose` and :mod:`~pipeline.viz.check` (so that none of them imports another)."""

from __future__ import annotations

from types import ModuleType
from typing import TYPE_CHECKING

from pipeline.datasets.storage import Location, atomic_file

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DPI = 200


def parts(out: Location, dataset: str) -> list[Location]:
    """The ``part-*.parquet`` files of ``out/dataset`` (``capability`` or ``dcc``), sorted."""
    found: list[Location] = sorted((out / dataset).glob("part-*.parquet"))
    return found


def style() -> ModuleType:
    """pyplot with the Agg backend and the figure style (fonts, SVG text as text)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(
        {
            "svg.fonttype": "none",
            "font.size": 9,
            "axes.titlesize": 9,
            "legend.fontsize": 8,
            "mathtext.fontset": "dejavusans",
        }
    )
    return plt


def save(fig: Figure, path: Location) -> list[Location]:
    """``path.png`` at :data:`DPI` dpi and ``path.svg`` (``path``: a local path or an object-store
    key, without the extension), each written atomically
    (:func:`~pipeline.datasets.storage.atomic_file`: on an object store a local temporary file,
    then one upload); the written paths."""
    out = []
    for ext in ("png", "svg"):
        p = path.with_name(f"{path.name}.{ext}")
        with atomic_file(p) as tmp:
            fig.savefig(tmp, format=ext, dpi=DPI if ext == "png" else None, bbox_inches="tight")
        out.append(p)
    return out
