"""The trade study's table: one column per system, a unit on every row, binding
margins said as such, and text that fits a 100-column terminal."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ._optimizer import OptimizedDesign

#: Width of the text the trade command prints (an ordinary terminal's 100 columns).
TEXT_WIDTH = 100

#: Units of the design parameters, by the case file's key (the last part of the
#: path); a parameter not listed is shown without one.
PARAMETER_UNITS = {
    "ejection_velocity": "m/s",
    "drag_area": "m^2",
    "total_impulse": "N s",
    "thrust": "N",
    "mass": "kg",
    "stroke": "m",
    "bore_area": "m^2",
    "initial_rate": "m/s",
    "specific_impulse": "s",
    "length": "m",
    "velocity": "m/s",
}

#: The margins' units as a table row gives them, and the footnote of those that
#: need one (optimize.constraint_margins gives the exact definitions).
MARGIN_ROW_UNITS = {
    "min_tension": "N",
    "full_stretch": "m/s *",
    "deployment_time": "s",
    "reaction_load": "N",
    "snatch_load": "N",
    "opening_load": "N",
    "failure_probability": "ln **",
}
MARGIN_NOTES = {
    "full_stretch": "* full_stretch: the rate at full stretch (m/s); short of full "
    "stretch, minus the length still in the bag (m)",
    "failure_probability": "** failure_probability: ln(allowed / smoothed "
    "probability of failure)",
}


def parameter_label(path: str) -> str:
    """A design parameter's row label: its path and unit."""
    unit = PARAMETER_UNITS.get(path.rsplit(".", 1)[-1])
    return f"{path} ({unit})" if unit else path


def margin_cell(design: OptimizedDesign, constraint: str) -> str:
    """A margin as the table shows it: binding ones as "0 (binding)" (the optimizer
    holds them at zero to its tolerance), the others signed."""
    if constraint not in design.margins:
        return ""
    if constraint in design.active:
        return "0 (binding)"
    return f"{design.margins[constraint]:+.4g}"


def margin_rows(designs: Sequence[OptimizedDesign]) -> list[tuple[str, list[str]]]:
    """One row per constraint any design has."""
    names = dict.fromkeys(c for d in designs for c in d.margins)
    rows = []
    for c in names:
        unit = MARGIN_ROW_UNITS.get(c)
        label = f"margin {c}" + (f" ({unit})" if unit else "")
        rows.append((label, [margin_cell(d, c) for d in designs]))
    return rows


def margin_notes(designs: Sequence[OptimizedDesign]) -> list[str]:
    """The footnotes the margin rows refer to."""
    names = {c for d in designs for c in d.margins}
    return [note for c, note in MARGIN_NOTES.items() if c in names]


def text_table(header: Sequence[str], rows: Sequence[tuple[str, Sequence[str]]]) -> str:
    """Rows as aligned text: labels left, cells right-aligned under the header."""
    rows = [("", list(header)), *rows]
    width = max(len(label) for label, _ in rows)
    cells = [max(len(row[1][i]) for row in rows) for i in range(len(header))]
    return "\n".join(
        (
            f"{label:<{width}}  "
            + "  ".join(f"{c:>{w}}" for c, w in zip(row, cells, strict=True))
        ).rstrip()
        for label, row in rows
    )


def wrapped(text: str) -> str:
    """A sentence wrapped to `TEXT_WIDTH`, its continuation lines indented."""
    return textwrap.fill(
        text, width=TEXT_WIDTH, subsequent_indent="  ", break_on_hyphens=False
    )
