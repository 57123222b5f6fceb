"""studio.export.number_csv: every cell reads back as exactly the table's value, whatever the table holds."""

from __future__ import annotations

import io
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from studio.export.number_csv import rows_text, write_rows


def read_back(text: str, k: int) -> np.ndarray:
    rows = [line.split(",") for line in text.splitlines()]
    assert all(len(r) == k for r in rows)
    return np.array([[float(c) if c else math.nan for c in r] for r in rows]).reshape(len(rows), k)


def expected(table: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(table), table + 0.0, np.nan)


@st.composite
def tables(draw):
    """Tables with runs of equal values, repeated columns, NaN, ±inf and -0.0 (the writer's shortcuts)."""
    n = draw(st.integers(1, 60))
    k = draw(st.integers(1, 5))
    values = draw(hnp.arrays(float, (n, k), elements=st.floats(allow_nan=True, allow_infinity=True)))
    run = draw(st.integers(1, 8))
    if draw(st.booleans()):
        values = np.repeat(values[::run], run, axis=0)[:n]  # held values
    if k > 1 and draw(st.booleans()):
        values[:, 1] = values[:, 0]  # a repeated column
    return values


@settings(max_examples=300, deadline=None)
@given(tables())
def test_cells_read_back_exactly(table):
    text = rows_text(table).decode("ascii")
    assert np.array_equal(read_back(text, table.shape[1]), expected(table), equal_nan=True)
    assert "-0," not in text + "," and "nan" not in text and "inf" not in text


def test_held_values_and_repeated_columns_take_the_shortcuts_and_read_back():
    rng = np.random.default_rng(1)
    n = 10_000
    held = np.repeat(rng.normal(0, 1, (n // 5, 2)), 5, axis=0)  # a gyro offset held per fusion period
    yaw = rng.uniform(0, 360, n)
    table = np.column_stack([np.arange(n) * 0.005, yaw, yaw, held])
    table[:7] = np.nan  # no orientation yet
    table[100:200, 3] = -0.0
    table[300:310, 4] = math.inf
    text = rows_text(table).decode("ascii")
    assert np.array_equal(read_back(text, 5), expected(table), equal_nan=True)
    lines = text.splitlines()
    assert lines[0] == ",,,," and lines[150].split(",")[3] == "0" and lines[305].split(",")[4] == ""


def test_chunked_writes_to_text_and_binary_streams_are_one_text():
    table = np.random.default_rng(2).normal(0, 1, (150_000, 3))
    text, binary = io.StringIO(), io.BytesIO()
    write_rows(text, table)
    write_rows(binary, table)
    assert binary.getvalue().decode("ascii") == text.getvalue()
    assert len(text.getvalue().splitlines()) == 150_000
    assert np.array_equal(read_back(text.getvalue(), 3), table)
    assert rows_text(np.zeros((3, 0))) == b"\n\n\n"
