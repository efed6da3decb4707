"""Measured ground-test motion: CSV files with a header and columns ``t,x[,rate]``."""

import csv
import math
import os

import numpy as np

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
        with open(path, newline="") as handle:
            rows = list(csv.reader(handle))
    except FileNotFoundError:
        raise MeasurementError(f"{name}: no such measurement file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise MeasurementError(f"{name}: cannot read: {error}") from None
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
    count = len(columns["t"])
    if count < MIN_POINTS:
        raise MeasurementError(
            f"{name}: {count} data rows; at least {MIN_POINTS} are needed"
        )
    data = {c: np.asarray(v) for c, v in columns.items()}
    steps = np.diff(data["t"])
    if np.any(steps <= 0):
        line = int(np.argmax(steps <= 0)) + 3
        raise MeasurementError(f"{name}: line {line}: column 't' is not increasing")
    return data


def write_measurements(path, time, x, rate=None) -> None:
    """Write a ``t,x[,rate]`` CSV file (the format `read_measurements` reads)."""
    columns = [("t", time), ("x", x)] + ([] if rate is None else [("rate", rate)])
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([c for c, _ in columns])
        for row in zip(*(np.asarray(v) for _, v in columns), strict=True):
            writer.writerow([repr(float(v)) for v in row])
