"""A run's rows read a chunk at a time: the files and eq. 21 equal those of the whole frame at once."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cosim.atomic_files import write_csv, write_csv_chunks, write_parquet_chunks
from cosim.master.block_recorder import BlockRecorder, RecordedBlock
from cosim.master.series import FrameSeries, as_series, every_kth
from cosim.xy.metrics import eq21
from cosim.xy.names import position, reference


def stage_frame(rows: int, seed: int = 1) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    t = np.arange(rows) * 1e-4
    return pd.DataFrame({"time": t, position("x"): np.sin(t) + rng.normal(0, 0.05, rows),
                         position("y"): np.cos(t) + rng.normal(0, 0.05, rows), reference("x"): np.sin(t),
                         reference("y"): np.cos(t), "other": rng.normal(size=rows)})


def test_csv_written_by_chunks_is_byte_for_byte_the_whole_frames(tmp_path):
    frame = stage_frame(40_000)
    frame.loc[7, "other"] = np.nan
    whole = write_csv(tmp_path / "whole.csv", frame).read_bytes()
    assert write_csv_chunks(tmp_path / "chunks.csv", FrameSeries(frame).chunks(999)).read_bytes() == whole
    assert whole.count(b"\n") == 40_001 and b",nan\n" in whole                   # NaN is "nan", not empty


def test_parquet_holds_every_row_and_column_exactly(tmp_path):
    frame = stage_frame(40_000)
    path = write_parquet_chunks(tmp_path / "t.parquet", FrameSeries(frame).chunks(16384))
    back = pd.read_parquet(path)
    assert list(back.columns) == list(frame.columns) and back.equals(frame)
    import pyarrow.parquet as pq

    assert pq.ParquetFile(path).num_row_groups == 3                      # one per chunk: memory stays bounded


def test_eq21_by_chunks_agrees_with_numpy_on_the_whole_run():
    frame = stage_frame(100_000)
    ex = (frame[reference("x")] - frame[position("x")]).to_numpy()
    ey = (frame[reference("y")] - frame[position("y")]).to_numpy()
    m = eq21(frame, start=0.5)
    keep = frame["time"].to_numpy() >= 0.5
    for key, errors in (("x", np.abs(ex)), ("y", np.abs(ey)), ("contour", np.hypot(ex, ey))):
        assert m[key]["mean"] == pytest.approx(np.mean(errors[keep]), rel=1e-13)
        assert m[key]["std"] == pytest.approx(np.std(errors[keep]), rel=1e-12)
    assert m["points"] == {"n": int(keep.sum()), "start": pytest.approx(0.5), "end": frame["time"].iloc[-1]}
    small = frame.iloc[:1000]                                            # one chunk: numpy's own numbers exactly
    assert eq21(small)["x"]["mean"] == float(np.mean(np.abs(ex[:1000])))


def test_every_kth_keeps_the_first_and_last_rows_evenly_spaced(tmp_path):
    recorder = BlockRecorder(tmp_path / "b.block", 10)
    recorder.start(["v"])
    for k in range(100_003):
        recorder.observe(float(k), np.array([2.0 * k]))
    recorder.finish()
    block = RecordedBlock(tmp_path / "b.block")
    picked = every_kth(block, 1000)
    k = -(-100_003 // 999)
    assert picked["time"].iloc[0] == 0 and picked["time"].iloc[-1] == 100_002 and len(picked) <= 1001
    assert (np.diff(picked["time"].to_numpy()[:-1]) == k).all() and (picked["v"] == 2 * picked["time"]).all()
    assert every_kth(FrameSeries(stage_frame(50)), 1000).equals(stage_frame(50))


def test_as_series_wraps_a_frame_and_passes_a_series_through(tmp_path):
    frame = stage_frame(30)
    wrapped = as_series(frame)
    assert isinstance(wrapped, FrameSeries) and wrapped.frame is frame and wrapped.rows == 30
    recorder = BlockRecorder(tmp_path / "b.block", 10)
    recorder.start(["rows", "chunks"])                # a frame with these columns is still a frame
    recorder.observe(0.0, np.array([1.0, 2.0]))
    recorder.finish()
    block = RecordedBlock(tmp_path / "b.block")
    assert as_series(block) is block and as_series(wrapped) is wrapped
    assert isinstance(as_series(block.to_dataframe()), FrameSeries)
    empty = as_series(None)
    assert isinstance(empty, FrameSeries) and empty.rows == 0 and empty.columns == ()


def test_a_block_holds_each_row_as_observed_whether_the_row_is_reused_or_not(tmp_path):
    """The execution observes one buffer, changed in place (``observe`` keeps a view of it); a program may
    give a new array, of other dtype, or one that is not contiguous, every time."""
    recorder = BlockRecorder(tmp_path / "b.block", 10)
    recorder.start(["a", "b", "c"])
    row = np.zeros(3)
    for k in range(5000):                             # past one window of 4096 rows
        row[:] = [k, -k, 0.5 * k]
        recorder.observe(0.1 * k, row)
        if k == 4999:
            assert RecordedBlock(tmp_path / "b.block").rows == 5000     # counted as written, before finish
    recorder.observe(1e3, np.array([1, 2, 3]))                          # integers
    recorder.observe(2e3, np.arange(6.0)[::2])                          # a strided view
    recorder.finish()
    data = RecordedBlock(tmp_path / "b.block").to_dataframe().to_numpy()
    k = np.arange(5000.0)
    assert data.shape == (5002, 4)
    assert (data[:5000] == np.column_stack([0.1 * k, k, -k, 0.5 * k])).all()
    assert data[5000].tolist() == [1e3, 1.0, 2.0, 3.0] and data[5001].tolist() == [2e3, 0.0, 2.0, 4.0]
