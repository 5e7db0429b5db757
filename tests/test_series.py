"""A run's rows read a chunk at a time: the files and eq. 21 equal those of the whole frame at once."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cosim.master.block_recorder import BlockRecorder, RecordedBlock
from cosim.master.series import FrameSeries, every_kth
from cosim.results import write_csv, write_csv_chunks, write_parquet_chunks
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
