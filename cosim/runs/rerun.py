"""``cosim rerun RUN_DIR``: repeat a run from the manifest in its ``run.json``, and tell whether it came out the same.

The scenario is rebuilt from the text the manifest recorded, at the file's
original path, so it is the same scenario even if the file has changed or
gone since, and its relative paths (CSV tables, ``fmu_dir``, a system's FMUs)
resolve as in the original run.  The FMUs cannot be recorded: a rerun refuses
to start if one is missing or its SHA-256 differs from the recorded one.  The
CLI runs the rebuilt scenario with the recorded options through the same
function as ``cosim run``, into ``RUN_DIR.rerun``, and ``first_difference``
compares the time series, the step log and the metrics byte for byte.
"""
from __future__ import annotations

import csv
import itertools
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.errors import CosimError, FmuError, listed
from cosim.input_limits import InputRefused, excerpt, read_bounded
from cosim.runs.manifest import resolved, sha256_bytes, sha256_file
from cosim.runs.run_options import RunOptions
from cosim.scenario.settings import Scenario
from cosim.scenario.sweep_cases import cases_from_text
from cosim.xy.xy_system import build_system

#: the files whose bytes a rerun must reproduce
COMPARED = ("timeseries.csv", "steps.csv", "metrics.json")


@dataclass(frozen=True)
class RecordedRun:
    """A run folder and the manifest its ``run.json`` holds."""

    folder: Path
    manifest: dict[str, Any]

    @classmethod
    def read(cls, folder: Path) -> "RecordedRun":
        """The run in ``folder``; an error says why a folder cannot be rerun (a malformed manifest: one line per
        problem)."""
        run_json = folder / "run.json"
        if not folder.is_dir():
            raise CosimError(f"{folder}: no such run folder")
        if not run_json.is_file():
            raise CosimError(f"{folder}: no run.json here, so not a folder that cosim run wrote")
        try:
            record = json.loads(read_bounded(run_json, "manifest_bytes").decode("utf-8"))
        except InputRefused as exc:
            raise CosimError(f"{run_json} {exc.reason}") from None
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise CosimError(f"{run_json}: cannot read it: {excerpt(str(exc))}") from None
        if not isinstance(record, dict):
            raise CosimError(f"{run_json}: expected a JSON object, found {type(record).__name__}")
        if record.get("kind") == "sweep":
            cases = sorted(p.parent.name for p in folder.glob("*/run.json"))
            raise CosimError(f"{folder} is a sweep's folder: rerun one case's folder, such as "
                             f"{folder / cases[0] if cases else folder / '<case>'}")
        manifest = record.get("manifest")
        if manifest is None or (isinstance(manifest, dict) and "scenario" not in manifest):
            raise CosimError(f"{run_json} has no run manifest with the scenario's text (a cosim older than the "
                             f"manifest wrote it): it cannot be rerun")
        if not isinstance(manifest, dict) or not isinstance(manifest["scenario"], dict) \
                or "text" not in manifest["scenario"]:
            shape = (f"manifest: expected a JSON object, found {type(manifest).__name__}" if not isinstance(manifest, dict)
                     else f"manifest.scenario: expected an object with the scenario's text, found "
                          f"{type(manifest['scenario']).__name__}")
            raise CosimError(f"{run_json}: the manifest cannot be rerun:\n  {shape}")
        problems = manifest_problems(manifest)
        if problems:
            raise CosimError(f"{run_json}: the manifest cannot be rerun:\n" + "\n".join(f"  {p}" for p in problems))
        return cls(folder, manifest)

    @property
    def scenario_file(self) -> Path:
        """The scenario file's absolute path when the run was made."""
        return Path(self.manifest["scenario"]["file"])

    @property
    def options(self) -> dict[str, Any]:
        """The ``cosim run`` options of the run (``manifest.run_options``)."""
        return dict(self.manifest["options"])

    @property
    def rerun_folder(self) -> Path:
        folder = self.folder if self.folder.name else self.folder.resolve()     # "." has a name once resolved
        return folder.with_name(folder.name + ".rerun")

    def text_note(self) -> str | None:
        """A line saying the recorded scenario text is not the one the run recorded the SHA-256 of (run.json was
        edited since), and that the rerun uses the text as it is now."""
        scenario = self.manifest["scenario"]
        now = sha256_bytes(scenario["text"].encode("utf-8"))
        if scenario["sha256"] is None or now == scenario["sha256"]:
            return None
        return (f"note: the scenario text in {self.folder / 'run.json'} is not the one the run recorded (sha256 "
                f"recorded {scenario['sha256']}, now {now}: the file was edited since); rerunning the text as it is "
                f"now")

    def scenario_note(self) -> str | None:
        """A line saying the scenario file has changed or gone since the run (the rerun uses the recorded text)."""
        file, recorded = self.scenario_file, self.manifest["scenario"]["sha256"]
        if not file.is_file():
            return f"note: {file} is gone; rerunning from the scenario text recorded in the manifest"
        try:
            present = sha256_file(file)
        except OSError as exc:
            return f"note: cannot read {file} ({exc}); rerunning from the scenario text recorded in the manifest"
        if present != recorded:
            return (f"note: {file} has changed since the run (sha256 recorded {recorded}, now {present}); "
                    f"rerunning from the scenario text recorded in the manifest")
        return None

    def cases(self) -> list[Scenario]:
        """The recorded scenario text's cases, read as if from the original file (errors name it)."""
        return cases_from_text(self.manifest["scenario"]["text"], self.scenario_file)

    def case(self, cases: list[Scenario]) -> Scenario:
        """The case that was run, among ``cases`` (one, unless the file is a sweep)."""
        name = self.manifest["scenario"]["resolved"]["name"]
        for case in cases:
            if case.name == name:
                return case
        raise CosimError(f"{self.folder}: the recorded scenario has no case {name!r} now; its cases are "
                         + listed([c.name for c in cases]))

    def resolution_note(self, scenario: Scenario) -> str | None:
        """A line saying the rebuilt scenario resolves differently from the recorded one (a changed CSV table,
        other defaults in this cosim), where it first differs."""
        difference = json_difference(self.manifest["scenario"]["resolved"], resolved(scenario))
        if difference is None:
            return None
        return (f"note: the scenario now resolves differently from the run's at {difference}; "
                f"the results may differ")

    def check_fmus(self, scenario: Scenario, fmu_dir: Path | None) -> None:
        """Refuse to rerun if an FMU the run used is missing or its SHA-256 has changed."""
        if self.manifest["kind"] == "monolithic":
            return
        present = {i.name: i.fmu for i in build_system(scenario, fmu_dir).instances}
        for fmu in self.manifest["fmus"]:
            path = present.get(fmu["instance"], Path(fmu["path"]))
            if not path.is_file():
                raise FmuError(f"{self.folder}: FMU {path} (instance {fmu['instance']}) is missing; the run used "
                               f"{fmu['path']} with sha256 {fmu['sha256']}: not rerunning")
            try:
                now = sha256_file(path)
            except OSError as exc:
                raise FmuError(f"{self.folder}: cannot read FMU {path} (instance {fmu['instance']}): {exc}") from None
            if now != fmu["sha256"]:
                raise FmuError(f"{self.folder}: FMU {path} (instance {fmu['instance']}) has changed since the run: "
                               f"sha256 recorded {fmu['sha256']}, now {now}: not rerunning")


#: what each part of a manifest must be for a rerun: (key path, what it is, the test)
_SHAPE = (
    ("kind", "\"co-simulation\" or \"monolithic\"", lambda v: v in ("co-simulation", "monolithic")),
    ("scenario.file", "a path (text)", lambda v: isinstance(v, str) and v != ""),
    ("scenario.sha256", "a SHA-256 (text) or null", lambda v: v is None or isinstance(v, str)),
    ("scenario.text", "the scenario file's text", lambda v: isinstance(v, str)),
    ("scenario.resolved", "an object with the case's name", lambda v: isinstance(v, dict)
     and isinstance(v.get("name"), str)),
    ("options", "an object", lambda v: isinstance(v, dict)),
    ("fmus", "a list of objects, each with an instance, a path and a sha256", lambda v: isinstance(v, list) and all(
        isinstance(f, dict) and isinstance(f.get("instance"), str) and isinstance(f.get("path"), str)
        and isinstance(f.get("sha256"), (str, type(None))) for f in v)),
)


def manifest_problems(manifest: dict[str, Any]) -> list[str]:
    """What keeps ``manifest`` from being rerun, one line each (none: it can be)."""
    problems = []
    for path, expected, fits in _SHAPE:
        value: Any = manifest
        for part in path.split("."):
            value = value.get(part, _MISSING) if isinstance(value, dict) else _MISSING
        if value is _MISSING:
            problems.append(f"manifest.{path}: missing (expected {expected})")
        elif not fits(value):
            problems.append(f"manifest.{path}: expected {expected}, found {_described(value)}")
    if isinstance(manifest.get("options"), dict):
        problems += [f"manifest.options.{p}" for p in RunOptions.problems(manifest["options"])]
    return problems


_MISSING = object()


def _described(value: Any) -> str:
    if value is None:
        return "null"
    kind = {list: "a list", dict: "an object", str: "a text", bool: "a boolean", int: "a number",
            float: "a number"}.get(type(value), type(value).__name__)
    return f"{kind} {excerpt(json.dumps(value))}"


def first_difference(recorded: Path, rerun: Path) -> tuple[list[str], str | None]:
    """The files compared and the first difference between the two runs' results (None: byte-identical)."""
    compared = []
    for name in COMPARED:
        a, b = recorded / name, rerun / name
        if not a.exists() and not b.exists():
            continue
        compared.append(name)
        if a.exists() != b.exists():
            return compared, f"{name} is only in the {'recorded run' if a.exists() else 'rerun'}"
        if _same_bytes(a, b):
            continue
        if name.endswith(".csv"):
            return compared, _csv_difference(name, a, b)
        try:
            difference = json_difference(json.loads(a.read_text()), json.loads(b.read_text()))
        except ValueError:
            difference = None
        return compared, f"{name} differs" + (f" first at {difference}" if difference else " (bytes)")
    return compared, None


def _same_bytes(a: Path, b: Path) -> bool:
    if os.path.getsize(a) != os.path.getsize(b):
        return False
    with open(a, "rb") as fa, open(b, "rb") as fb:
        while True:
            block = fa.read(1 << 20)
            if block != fb.read(1 << 20):
                return False
            if not block:
                return True


def _csv_difference(name: str, a: Path, b: Path) -> str:
    """Where two CSV files first differ: the line, the first column's value there (the time) and the column."""
    with open(a, newline="", encoding="utf-8") as fa, open(b, newline="", encoding="utf-8") as fb:
        recorded, rerun = csv.reader(fa), csv.reader(fb)
        header, other = next(recorded, []), next(rerun, [])
        if header != other:
            return f"{name}: the columns differ: recorded {', '.join(header)}; rerun {', '.join(other)}"
        for line, (x, y) in enumerate(itertools.zip_longest(recorded, rerun), start=2):
            if x == y:
                continue
            if x is None or y is None:
                return (f"{name}: the {'rerun' if x is None else 'recorded run'} has more rows (the other ends "
                        f"at line {line - 1})")
            column = next(j for j, (u, v) in enumerate(itertools.zip_longest(x, y)) if u != v)
            label = header[column] if column < len(header) else f"field {column + 1}"
            at = f" ({header[0]} = {x[0]})" if header and x else ""
            return (f"{name} differs first at line {line}{at}, column {label}: recorded "
                    f"{x[column] if column < len(x) else '(none)'}, rerun {y[column] if column < len(y) else '(none)'}")
    return f"{name}: the bytes differ, not the values (line ends or quoting)"


def json_difference(a: Any, b: Any, path: str = "") -> str | None:
    """The first key path where two JSON values differ, with both values; None when they are equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in list(a) + [k for k in b if k not in a]:
            where = f"{path}.{key}" if path else str(key)
            if key not in a or key not in b:
                return f"{where}: {'only in the rerun' if key not in a else 'only in the recorded run'}"
            found = json_difference(a[key], b[key], where)
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            found = json_difference(x, y, f"{path}[{i}]")
            if found:
                return found
        return None
    if a == b and type(a) is type(b):
        return None
    return f"{path or '(top)'}: recorded {json.dumps(a)[:200]}, now {json.dumps(b)[:200]}"
