"""The compare workflow (``dcmap compare``): compare two designs, write ``compare/`` into the first run.

This module owns the order of the writes of ``OUT/compare/``, a derived output: its manifest is
dropped first (the output is absent until it is whole), then the figures are written (given by
the caller as ``write_figures``: :func:`pipeline.viz.compare.write_compare_figures`, wired by
:func:`pipeline.api.compare`), then the dataset and the summary with the manifest last
(:func:`pipeline.datasets.compare.write_compare`). The comparison itself is
:func:`pipeline.datasets.compare.compare_runs`. It imports nothing of ``viz``; it may import the
datasets layer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from pipeline.datasets.compare_options import CompareOptions
from pipeline.datasets.derived import writes_output
from pipeline.datasets.storage import storage_errors

if TYPE_CHECKING:
    from pipeline.datasets.compare import Comparison
    from pipeline.datasets.storage import Location

#: Draws the comparison's figures into a folder: (the files written, the overlay note or None).
FigureWriter = Callable[["Comparison", "Location"], "tuple[list[Location], str | None]"]


@storage_errors
@writes_output("compare")
def run_compare(
    out: str,
    out2: str | None = None,
    opts: CompareOptions = CompareOptions(),
    *,
    write_figures: FigureWriter | None = None,
) -> tuple[Comparison, list[Location], str | None]:
    """``dcmap compare``: compare (:func:`pipeline.datasets.compare.compare_runs`, as ``opts``
    says), write the figures (``write_figures``; None: no figures) and the ``compare/`` dataset
    into the first run; (comparison, files, overlay note). Configurations in proven collision on
    either side are left out unless ``opts.include_colliding`` (issue 35)."""
    from pipeline.datasets import derived
    from pipeline.datasets.compare import compare_runs, write_compare

    cmp = compare_runs(out, out2, opts)
    derived.drop_output_manifest(cmp.a.out / "compare")  # absent until write_compare writes it last
    files, note = write_figures(cmp, cmp.a.out / "compare") if write_figures is not None else ([], None)
    if note:
        cmp.summary["overlay"] = note
    return cmp, write_compare(cmp, files) + files, note
