"""Result files: written atomically, with the permissions any other file would get."""
from __future__ import annotations

import os
import stat

import pytest

from cosim.results import write_atomically, write_json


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
