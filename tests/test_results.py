"""Result files: written atomically, with the permissions any other file would get."""
from __future__ import annotations

import os
import stat

import numpy as np
import pandas as pd
import pytest

from cosim.results import write_atomically, write_csv, write_json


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
    assert path.read_text() == "time,x,reason\n0,nan,\n0.10000000000000001,1.5,diverged\n"
    back = pd.read_csv(path)
    assert np.isnan(back["x"][0]) and back["x"][1] == 1.5 and pd.isna(back["reason"][0])
    assert frame.equals(original)                                      # the caller's frame is not changed
