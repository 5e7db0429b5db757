"""The run manifest in run.json, and `cosim rerun` repeating a run from it."""
from __future__ import annotations

import datetime
import hashlib
import importlib.metadata
import json
import shutil
import subprocess

import pytest
from conftest import REPO, SCENARIOS
from fmpy import read_model_description

from cosim.cli import main
from cosim.runs.rerun import first_difference, json_difference


def sha256(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_json(folder) -> dict:
    return json.loads((folder / "run.json").read_text())


@pytest.fixture(scope="module")
def recorded(fmu_dir, tmp_path_factory):
    """A 0.2 s run of paper_circle, made the way a user makes one."""
    out = tmp_path_factory.mktemp("recorded") / "paper_circle"
    assert main(["run", str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.2", "--fmu-dir", str(fmu_dir),
                 "--out", str(out)]) == 0
    return out


def copy_of(folder, tmp_path):
    """The run folder copied elsewhere (its manifest still names the same scenario and FMUs)."""
    return shutil.copytree(folder, tmp_path / folder.name)


def test_the_manifest_names_the_scenario_the_fmus_and_the_software(recorded, fmu_dir):
    manifest = run_json(recorded)["manifest"]
    scenario_file = SCENARIOS / "paper_circle.yaml"
    assert manifest["kind"] == "co-simulation" and manifest["solver"] is None and manifest["status"] == "complete"
    assert manifest["scenario"]["file"] == str(scenario_file)
    assert manifest["scenario"]["sha256"] == sha256(scenario_file)
    assert manifest["scenario"]["text"] == scenario_file.read_text()
    resolved = manifest["scenario"]["resolved"]
    assert resolved["duration"] == 0.2 and resolved["step"] == 2e-4 and resolved["metrics_start"] == 0.0
    assert resolved["setup"]["references"]["y"] == {"type": "Sinusoid", "amplitude": 1.0, "angular_frequency": 1.0,
                                                    "phase": 0.0, "offset": 0.0}
    assert manifest["overrides"] == {"duration": 0.2, "fmu_dir": str(fmu_dir)}
    assert [f["instance"] for f in manifest["fmus"]] == ["stage", "controller_x", "controller_y"]
    for fmu in manifest["fmus"]:
        path = fmu_dir / f"{fmu['model_name']}.fmu"
        description = read_model_description(str(path))
        assert fmu["path"] == str(path) and fmu["sha256"] == sha256(path)
        assert fmu["guid"] == description.guid and fmu["generation_tool"] == description.generationTool
    software = manifest["software"]
    assert software["packages"] == {name: importlib.metadata.version(name)
                                    for name in ("fmpy", "pythonfmu", "numpy", "scipy", "pandas")}
    assert software["cosim"]["version"] == importlib.metadata.version("cosim")
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:                                   # the tests run from a checkout
        assert software["cosim"]["git"]["commit"] == head.stdout.strip()
        assert isinstance(software["cosim"]["git"]["dirty"], bool)
    started, ended = (datetime.datetime.fromisoformat(manifest[k]) for k in ("started", "ended"))
    assert started.utcoffset() == datetime.timedelta(0) and started <= ended
    assert (ended - started).total_seconds() < 60


def test_runs_with_and_without_sgn_epsilon_write_different_manifests(fmu_dir, tmp_path):
    """Before the manifest, the two run.json files were identical while the results differed (from t = 0.048 s)."""
    base = ["run", str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.05", "--fmu-dir", str(fmu_dir)]
    assert main([*base, "--out", str(tmp_path / "sharp")]) == 0
    assert main([*base, "--sgn-epsilon", "1e-3", "--out", str(tmp_path / "smooth")]) == 0
    sharp, smooth = run_json(tmp_path / "sharp"), run_json(tmp_path / "smooth")
    settings = ("manifest", "wall_time_s", "fmi_calls")      # two more fmi2SetReal: the parameters
    assert {k: v for k, v in sharp.items() if k not in settings} == {k: v for k, v in smooth.items()
                                                                    if k not in settings}
    assert (tmp_path / "sharp" / "timeseries.csv").read_bytes() != (tmp_path / "smooth" / "timeseries.csv").read_bytes()
    assert smooth["manifest"]["overrides"]["sgn_epsilon"] == 1e-3 and "sgn_epsilon" not in sharp["manifest"]["overrides"]
    stage = (smooth["manifest"]["scenario"]["resolved"]["setup"]["stage_parameters"],
             sharp["manifest"]["scenario"]["resolved"]["setup"]["stage_parameters"])
    assert stage[0]["x.sgn_epsilon"] == stage[0]["y.sgn_epsilon"] == 1e-3 and "x.sgn_epsilon" not in stage[1]


def test_a_rerun_is_byte_identical(recorded, capsys):
    capsys.readouterr()
    assert main(["rerun", str(recorded)]) == 0
    rerun = recorded.with_name("paper_circle.rerun")
    assert capsys.readouterr().out.splitlines()[-1] == (f"rerun of {recorded} in {rerun}: byte-identical "
                                                         f"(timeseries.csv, metrics.json)")
    assert (rerun / "timeseries.csv").read_bytes() == (recorded / "timeseries.csv").read_bytes()
    assert run_json(rerun)["manifest"]["scenario"]["sha256"] == run_json(recorded)["manifest"]["scenario"]["sha256"]


def test_a_tampered_time_series_is_named_with_its_line_and_column(recorded, tmp_path, capsys):
    folder = copy_of(recorded, tmp_path)
    lines = (folder / "timeseries.csv").read_text().splitlines(keepends=True)
    fields = lines[499].split(",")
    fields[3] = "0.5"                                     # line 500, column stage.y.position
    lines[499] = ",".join(fields)
    (folder / "timeseries.csv").write_text("".join(lines))
    capsys.readouterr()
    assert main(["rerun", str(folder)]) == 1
    original = (recorded / "timeseries.csv").read_text().splitlines()[499].split(",")
    assert capsys.readouterr().out.splitlines()[-1] == (
        f"rerun of {folder} in {folder}.rerun: NOT identical: timeseries.csv differs first at line 500 "
        f"(time = {original[0]}), column stage.y.position: recorded 0.5, rerun {original[3]}")


def test_a_changed_fmu_is_refused_before_anything_runs(fmu_dir, tmp_path, capsys):
    fmus = shutil.copytree(fmu_dir, tmp_path / "fmus")
    out = tmp_path / "run"
    assert main(["run", str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.01", "--fmu-dir", str(fmus),
                 "--out", str(out)]) == 0
    stage = fmus / "XYStage.fmu"
    recorded = sha256(stage)
    data = bytearray(stage.read_bytes())
    data[len(data) // 2] ^= 0xFF                          # the archive is broken: the hash check must come first
    stage.write_bytes(bytes(data))
    capsys.readouterr()
    assert main(["rerun", str(out)]) == 2
    assert capsys.readouterr().err == (f"error: {out}: FMU {stage} (instance stage) has changed since the run: "
                                       f"sha256 recorded {recorded}, now {sha256(stage)}: not rerunning\n")
    assert not (tmp_path / "run.rerun").exists()


def test_a_rerun_uses_the_recorded_text_and_the_original_folder_for_relative_paths(fmu_dir, tmp_path, capsys):
    """The scenario file is gone; its CSV table (data/...) is still found beside where the file was."""
    shutil.copy(SCENARIOS / "csv_trajectory.yaml", tmp_path)
    shutil.copytree(SCENARIOS / "data", tmp_path / "data")
    out = tmp_path / "run"
    assert main(["run", str(tmp_path / "csv_trajectory.yaml"), "--duration", "0.05", "--fmu-dir", str(fmu_dir),
                 "--out", str(out), "--no-figures"]) == 0
    (tmp_path / "csv_trajectory.yaml").unlink()
    capsys.readouterr()
    assert main(["rerun", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err == (f"note: {tmp_path / 'csv_trajectory.yaml'} is gone; rerunning from the scenario text "
                            f"recorded in the manifest\n")
    assert captured.out.splitlines()[-1].endswith("byte-identical (timeseries.csv, metrics.json)")


@pytest.mark.slow
def test_a_sweep_case_and_a_monolithic_run_rerun_alike(fmu_dir, tmp_path, capsys):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text((SCENARIOS / "paper_circle.yaml").read_text() + "sweep:\n  controller.k1: [1, 2]\n")
    assert main(["run", str(sweep), "--duration", "0.02", "--fmu-dir", str(fmu_dir), "--out",
                 str(tmp_path / "sweep"), "--no-figures"]) == 0
    case = tmp_path / "sweep" / "paper_circle[controller.k1=2]"
    assert run_json(case)["manifest"]["scenario"]["case"] == "paper_circle[controller.k1=2]"
    assert main(["rerun", str(case)]) == 0
    capsys.readouterr()
    assert main(["rerun", str(tmp_path / "sweep")]) == 2
    assert capsys.readouterr().err == (f"error: {tmp_path / 'sweep'} is a sweep's folder: rerun one case's folder, "
                                       f"such as {tmp_path / 'sweep' / 'paper_circle[controller.k1=1]'}\n")
    mono = tmp_path / "mono"
    assert main(["run", str(SCENARIOS / "paper_circle.yaml"), "--duration", "0.05", "--monolithic", "--rtol", "1e-8",
                 "--out", str(mono)]) == 0
    manifest = run_json(mono)["manifest"]
    assert manifest["kind"] == "monolithic" and manifest["fmus"] == []
    assert manifest["solver"] == {"method": "DOP853", "rtol": 1e-8, "atol": 1e-12}
    capsys.readouterr()
    assert main(["rerun", str(mono)]) == 0
    assert capsys.readouterr().out.splitlines()[-1].endswith("byte-identical (timeseries.csv, metrics.json)")
    assert run_json(tmp_path / "mono.rerun")["manifest"]["solver"] == manifest["solver"]


def test_a_folder_without_a_manifest_is_refused(tmp_path, capsys):
    (tmp_path / "run.json").write_text('{"status": "complete"}')
    assert main(["rerun", str(tmp_path)]) == 2
    assert capsys.readouterr().err == (f"error: {tmp_path / 'run.json'} has no run manifest with the scenario's "
                                       f"text (a cosim older than the manifest wrote it): it cannot be rerun\n")


def test_differences_are_named_by_file_and_key(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for folder, mean in ((a, 0.25), (b, 0.5)):
        folder.mkdir()
        (folder / "timeseries.csv").write_text("time,x\n0,nan\n")
        (folder / "metrics.json").write_text(json.dumps({"eq21": {"x": {"mean": mean}}}))
    assert first_difference(a, b) == (["timeseries.csv", "metrics.json"],
                                      "metrics.json differs first at eq21.x.mean: recorded 0.25, now 0.5")
    (b / "metrics.json").unlink()
    assert first_difference(a, b)[1] == "metrics.json is only in the recorded run"
    (b / "timeseries.csv").write_text("time,x\n0,nan\n1,2\n")
    assert first_difference(a, b)[1] == "timeseries.csv: the rerun has more rows (the other ends at line 2)"
    assert json_difference({"a": [1, 2]}, {"a": [1, 2.5]}) == "a[1]: recorded 2, now 2.5"
    assert json_difference({"a": 1}, {"a": 1, "b": 2}) == "b: only in the rerun"
