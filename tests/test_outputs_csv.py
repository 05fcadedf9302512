"""The time series' CSV text: every cell ``repr`` of its double, whatever formats the cells in bulk.

:func:`mecanum_twin.io.files.float_table_csv` formats with Arrow's cast where Arrow's text is ``repr``'s and with
``repr`` elsewhere; these tests hold its text to the plain ``",".join(map(repr, row))`` over doubles of every
magnitude, every bit pattern and the edges of the ranges it splits at.
"""
from __future__ import annotations

import numpy as np
import pytest

from mecanum_twin.io.files import float_table_csv


def _by_repr(header, table) -> str:
    rows = np.asarray(table, float).tolist()
    return "\n".join([",".join(header)] + [",".join(map(repr, row)) for row in rows]) + "\n"


def _edges() -> np.ndarray:
    """Around each power of ten where a notation could switch, 40 doubles each side, both signs; the specials."""
    out = []
    for p in range(-12, 22):
        for way in (0.0, np.inf):
            x = 10.0 ** p
            for _ in range(40):
                out += [x, -x]
                x = np.nextafter(x, way)
    out += [np.nan, -np.nan, np.inf, -np.inf, 0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308,
            1.7976931348623157e308, 0.1, 0.5, 1.0, 3.0, 1e15 + 0.5, 123456789.125]
    return np.array(out)


def _cases():
    rng = np.random.default_rng(25)
    n = 200_000
    magnitudes = 10.0 ** rng.uniform(-12, 22, n) * rng.choice([-1.0, 1.0], n)
    return {
        "every magnitude": magnitudes,
        "few digits": np.round(magnitudes, rng.integers(0, 9)),
        "whole numbers": np.trunc(magnitudes / 1e-3),
        "bit patterns": rng.integers(0, 2**64, n, dtype=np.uint64).view(np.float64),
        "edges": _edges(),
    }


@pytest.mark.parametrize("name", list(_cases()))
def test_each_cell_is_the_repr_of_its_double(name):
    x = _cases()[name]
    table = x[: len(x) // 4 * 4].reshape(-1, 4)
    header = ["a", "b", "c", "d"]
    assert float_table_csv(header, table) == _by_repr(header, table)


@pytest.mark.parametrize("shape", [(0, 3), (3, 0), (0, 0), (1, 1)])
def test_an_empty_or_one_cell_table(shape):
    table = np.full(shape, 0.25)
    header = [f"c{j}" for j in range(shape[1])]
    assert float_table_csv(header, table) == _by_repr(header, table)


def test_a_run_s_time_series_text_is_unchanged():
    from mecanum_twin.sim.outputs import timeseries_columns, timeseries_csv
    from mecanum_twin.sim.scenario import load_scenario
    from mecanum_twin.sim.simulate import simulate

    res = simulate(load_scenario("circle", ["duration=2.0"]))
    cols = timeseries_columns(res)
    assert timeseries_csv(res) == _by_repr([c for c, _ in cols], np.column_stack([v for _, v in cols]))
