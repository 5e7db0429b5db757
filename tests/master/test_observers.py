"""master/observers.py: what each observer keeps of the communication points."""
import numpy as np
import pandas as pd

from cosim.master.observers import CsvStreamObserver, LastValueObserver, RecordingObserver


def feed(observer, rows):
    observer.start(["a", "b"])
    for k in range(rows):
        observer.observe(0.1 * k, np.array([k, -k / 3]))
    observer.finish()


def test_the_recorder_grows_past_its_initial_size_and_keeps_every_row():
    recorder = RecordingObserver(initial_rows=2)
    feed(recorder, 5)
    frame = recorder.to_dataframe()
    assert list(frame.columns) == ["time", "a", "b"] and len(frame) == 5
    assert frame["b"].iloc[4] == -4 / 3 and frame["time"].iloc[3] == 0.1 * 3


def test_rows_passed_on_a_block_at_a_time_are_recorded_as_one_at_a_time():
    one, blocks = RecordingObserver(initial_rows=2), RecordingObserver(initial_rows=2)
    feed(one, 23)
    blocks.start(["a", "b"])
    times, rows = 0.1 * np.arange(23), np.array([[k, -k / 3] for k in range(23)])
    for first, last in ((0, 1), (1, 9), (9, 9), (9, 23)):          # past the initial size twice in one block
        blocks.observe_rows(times[first:last], rows[first:last])
    blocks.finish()
    assert blocks.rows == 23 and blocks.to_dataframe().equals(one.to_dataframe())


def test_the_stream_writes_17_digits_and_renames_the_partial_file_when_finished(tmp_path):
    path = tmp_path / "rows.csv"
    stream = CsvStreamObserver(path, flush_every=2)
    stream.start(["a", "b"])
    stream.observe(0.0, np.array([1.0, 1 / 3]))
    assert (tmp_path / "rows.csv.partial").exists() and not path.exists()
    stream.finish()
    frame = pd.read_csv(path)
    assert frame["b"].iloc[0] == 1 / 3 and not (tmp_path / "rows.csv.partial").exists()


def test_the_last_value_observer_keeps_the_newest_point_by_name():
    last = LastValueObserver()
    feed(last, 3)
    assert last.time == 0.1 * 2 and last.values == {"a": 2.0, "b": -2 / 3}
