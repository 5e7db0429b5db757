"""Result files: written atomically, with the permissions any other file would get."""
from __future__ import annotations

import os
import stat

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cosim import atomic_files as results
from cosim.atomic_files import float_rows, format_float, write_atomically, write_csv, write_csv_chunks, write_json
from cosim.master.observers import CsvStreamObserver


def test_a_result_file_gets_the_umask_permissions_and_no_temporary_is_left(tmp_path):
    old = os.umask(0o022)
    try:
        path = write_json(tmp_path / "sub" / "run.json", {"status": "complete"})
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert [p.name for p in path.parent.iterdir()] == ["run.json"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = write_json(tmp_path / "run.json", {"status": "complete"})

    def fail(p):
        p.write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_atomically(path, fail)
    assert path.read_text().startswith("{") and [p.name for p in tmp_path.iterdir()] == ["run.json"]


def test_nan_is_written_as_nan_and_a_missing_text_as_an_empty_cell(tmp_path):
    frame = pd.DataFrame({"time": [0.0, 0.1], "x": [np.nan, 1.5], "reason": [None, "diverged"]})
    original = frame.copy()
    path = write_csv(tmp_path / "t.csv", frame)
    assert path.read_text() == "time,x,reason\n0.0,nan,\n0.1,1.5,diverged\n"
    back = pd.read_csv(path)
    assert np.isnan(back["x"][0]) and back["x"][1] == 1.5 and pd.isna(back["reason"][0])
    assert frame.equals(original)                                      # the caller's frame is not changed


def test_floats_are_written_as_the_shortest_text_that_reads_back_the_same():
    assert [format_float(x) for x in (0.1, 3 * 0.1, 2e-4 * 3, 1e16, 5e-324, -0.0, np.nan, -np.inf, np.float64(0.05))] \
        == ["0.1", "0.30000000000000004", "0.0006000000000000001", "1e+16", "5e-324", "-0.0", "nan", "-inf", "0.05"]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(values=arrays(np.float64, st.tuples(st.integers(1, 40), st.integers(1, 4)),
                     elements=st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)),
       split=st.integers(0, 40))
def test_every_float_reads_back_bit_for_bit_and_every_writer_writes_the_same_bytes(values, split, tmp_path):
    columns = [f"c{i}" for i in range(values.shape[1])]
    frame = pd.DataFrame(values, columns=columns)
    whole = write_csv(tmp_path / "whole.csv", frame)
    back = pd.read_csv(whole)[columns].to_numpy(dtype=np.float64)
    nan = np.isnan(values)
    assert np.array_equal(np.isnan(back), nan)
    assert np.array_equal(back.view(np.uint64)[~nan], values.view(np.uint64)[~nan])   # -0.0 and subnormals too
    chunks = write_csv_chunks(tmp_path / "chunks.csv", [frame.iloc[:split], frame.iloc[split:]])
    assert chunks.read_bytes() == whole.read_bytes()
    stream = CsvStreamObserver(tmp_path / "stream.csv")             # time is a column like any other here
    stream.start(columns[1:])
    for row in values:
        stream.observe(row[0], row[1:])
    stream.finish()
    assert stream.path.read_bytes() == whole.read_bytes().replace(b"c0", b"time", 1)


def _hard_floats() -> np.ndarray:
    """Random bit patterns (every magnitude, subnormals, NaNs with payloads), decimals of every decade from 1e-12
    to 1e21, whole numbers, the powers of ten and their neighbours: where the layouts of texts differ."""
    rng = np.random.default_rng(12)
    powers = 10.0 ** np.arange(-323, 309)
    return np.concatenate([rng.integers(0, 2**64, 150_000, dtype=np.uint64).view(np.float64),
                           rng.uniform(-1, 1, 150_000) * 10.0 ** rng.integers(-12, 22, 150_000),
                           np.round(rng.uniform(-2e9, 2e9, 20_000)), powers, -powers,
                           np.nextafter(powers, 0), np.nextafter(powers, np.inf),
                           [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, 2.2250738585072014e-308]])


def test_the_fast_float_rows_are_repr_s_text_and_read_back_bit_for_bit(tmp_path):
    """``float_rows`` takes Arrow's text, fixed where its layout is not ``repr``'s: the text is ``repr``'s, byte
    for byte, on 300,000 values where the layouts differ, and reads back as the same bits."""
    assert results._arrow_writes_repr()              # the fast path is the one measured here
    values = _hard_floats()
    values = values[:len(values) // 7 * 7].reshape(-1, 7)
    text = float_rows(values)
    assert text == "".join(",".join(map(repr, row)) + "\n" for row in values.tolist())
    path = tmp_path / "floats.csv"
    path.write_text("a,b,c,d,e,f,g\n" + text)
    back = pd.read_csv(path).to_numpy(dtype=np.float64)
    nan = np.isnan(values)
    assert np.array_equal(np.isnan(back), nan) and np.array_equal(back.view(np.uint64)[~nan],
                                                                  values.view(np.uint64)[~nan])
    assert results._arrow_rows(np.array([[1.0, -0.0, np.nan]])) == "1.0,-0.0,nan\n"
    assert float_rows(np.zeros((0, 3))) == ""


def test_without_arrow_s_text_the_rows_are_joined_reprs(monkeypatch):
    """A pyarrow whose text at the edges is not ``repr``'s after the fixes: ``float_rows`` writes the ``repr``s."""
    values = np.array([[1e-4, 123456789.0, 1e-5], [0.1, -0.0, np.nan]] * results.ARROW_FROM)
    monkeypatch.setattr(results, "_arrow_rows", lambda v: "1e-4,123456789,1e-5\n0.1,-0,nan\n")
    results._arrow_writes_repr.cache_clear()
    try:
        assert not results._arrow_writes_repr()
        assert float_rows(values) == "0.0001,123456789.0,1e-05\n0.1,-0.0,nan\n" * results.ARROW_FROM
    finally:
        results._arrow_writes_repr.cache_clear()
