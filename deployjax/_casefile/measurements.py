"""Measured ground-test motion: CSV files with a header and columns ``t,x[,rate]``."""

import csv
import io
import math
import os

import numpy as np

from .source import InputFileError, read_input_text

#: Fewest measured points `read_measurements` accepts.
MIN_POINTS = 10


class MeasurementError(ValueError):
    """A measurement file that cannot be used; the message says where and why."""


def read_measurements(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read ``t`` (s), ``x`` (m) and, if present, ``rate`` (m/s) from a CSV file.

    The first line is a header naming the columns (any order; ``t`` and ``x``
    required, ``rate`` optional, nothing else). Every value must be a finite number,
    ``t`` strictly increasing, and there must be at least `MIN_POINTS` rows.
    Raises `MeasurementError` naming the file, line and column otherwise.
    """
    name = os.fspath(path)
    try:
        text = read_input_text(path, what="measurement file")
    except InputFileError as error:
        raise MeasurementError(f"{name}: {error}") from None
    rows = list(csv.reader(io.StringIO(text, newline="")))
    rows = [row for row in rows if any(cell.strip() for cell in row)]
    if not rows:
        raise MeasurementError(f"{name}: empty file (expected a header t,x[,rate])")
    header = [cell.strip() for cell in rows[0]]
    allowed = {"t", "x", "rate"}
    unknown = [c for c in header if c not in allowed]
    if unknown:
        raise MeasurementError(
            f"{name}: line 1: unknown column {unknown[0]!r} (the header names the "
            "columns t, x and optionally rate)"
        )
    for required in ("t", "x"):
        if required not in header:
            raise MeasurementError(f"{name}: line 1: missing column {required!r}")
    if len(set(header)) != len(header):
        raise MeasurementError(f"{name}: line 1: a column is named twice")
    columns: dict[str, list[float]] = {c: [] for c in header}
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise MeasurementError(
                f"{name}: line {line}: expected {len(header)} values, got {len(row)}"
            )
        for column, cell in zip(header, row, strict=True):
            try:
                value = float(cell)
            except ValueError:
                raise MeasurementError(
                    f"{name}: line {line}: column {column!r}: not a number: {cell!r}"
                ) from None
            if not math.isfinite(value):
                raise MeasurementError(
                    f"{name}: line {line}: column {column!r}: not finite: {cell!r}"
                )
            columns[column].append(value)
    data = {c: np.asarray(v) for c, v in columns.items()}
    check_record(data["t"], data["x"], data.get("rate"), name=name, first_line=2)
    return data


#: How far outside 0 .. total length a measured position may be (a fraction of the
#: total length): measurement noise, not a record of another parachute.
POSITION_TOLERANCE = 0.01


def check_record(
    time,
    x,
    rate=None,
    *,
    total_length: float | None = None,
    name: str = "measurements",
    first_line: int | None = None,
) -> None:
    """The rules of a ground-test record, for the CSV file and for arrays given to
    [`fit_resistance`][deployjax.fit_resistance] alike: one dimension each and the
    same length, at least `MIN_POINTS` points, every value finite, times from 0 on
    (t >= 0) and strictly increasing, and with ``total_length`` (m) the positions
    within 0 .. total length (to `POSITION_TOLERANCE` of it).

    Raises:
        MeasurementError: naming ``name`` and, from a file (``first_line``: the
            line of the first point), the line and column.
    """

    def where(index: int, column: str) -> str:
        line = f"line {first_line + index}: " if first_line is not None else ""
        point = "" if first_line is not None else f" (point {index})"
        return f"{name}: {line}column {column!r}{point}"

    columns = {"t": time, "x": x} | ({} if rate is None else {"rate": rate})
    arrays = {}
    for column, values in columns.items():
        try:
            array = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise MeasurementError(
                f"{name}: {column}: not an array of numbers"
            ) from None
        if array.ndim != 1:
            raise MeasurementError(
                f"{name}: {column}: expected one dimension, got shape {array.shape}"
            )
        bad = ~np.isfinite(array)
        if bad.any():
            raise MeasurementError(f"{where(int(np.argmax(bad)), column)}: not finite")
        arrays[column] = array
    count = len(arrays["t"])
    if any(len(a) != count for a in arrays.values()):
        raise MeasurementError(
            f"{name}: t, x and rate must have one value per point "
            f"(lengths {', '.join(str(len(a)) for a in arrays.values())})"
        )
    if count < MIN_POINTS:
        raise MeasurementError(
            f"{name}: {count} data rows; at least {MIN_POINTS} are needed"
        )
    t = arrays["t"]
    if t[0] < 0.0:
        raise MeasurementError(
            f"{where(0, 't')}: times start at 0 (the ejection), got {t[0]!r}"
        )
    steps = np.diff(t)
    if np.any(steps <= 0):
        raise MeasurementError(
            f"{where(int(np.argmax(steps <= 0)) + 1, 't')}: is not increasing"
        )
    if total_length is not None:
        slack = POSITION_TOLERANCE * total_length
        outside = (arrays["x"] < -slack) | (arrays["x"] > total_length + slack)
        if outside.any():
            i = int(np.argmax(outside))
            raise MeasurementError(
                f"{where(i, 'x')}: {arrays['x'][i]!r} m is outside the deployment "
                f"(0 to the total length {total_length:g} m)"
            )


def write_measurements(path, time, x, rate=None) -> None:
    """Write a ``t,x[,rate]`` CSV file (the format `read_measurements` reads)."""
    columns = [("t", time), ("x", x)] + ([] if rate is None else [("rate", rate)])
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([c for c, _ in columns])
        for row in zip(*(np.asarray(v) for _, v in columns), strict=True):
            writer.writerow([repr(float(v)) for v in row])
