"""Every way an FMU file can be wrong gives exit 2 and one message naming it, never a traceback or a stray file.

The bad FMUs are the project's PidController.fmu tampered with by zipfile: not a
zip, cut short, without or with a broken modelDescription.xml, another FMI
version, model exchange only, no binary for this platform or a misnamed one, a
binary that does not load, members that point outside the archive, symlinks,
and zip bombs.  Each goes through ``cosim run`` and ``cosim check`` (``cli.main``,
in this process) with a private temp folder that must be empty afterwards.
"""
from __future__ import annotations

import os
import re
import stat
import tempfile
import zipfile
from pathlib import Path
from typing import Callable

import pytest

from cosim import cli
from cosim.errors import FmuError
from cosim.fmu_build import fmu_path
from cosim.master.algorithms.fixed_step import Jacobi
from cosim.master.execution import Execution
from cosim.master.fmi import zip_safety
from cosim.master.fmi.archive import FmuArchive
from cosim.master.fmi.fmu_loader import FmuLoader
from cosim.master.system_spec import InstanceSpec, SystemSpec

MiB = 1 << 20
MD = "modelDescription.xml"
SO = "binaries/linux64/PidController.so"


@pytest.fixture(scope="module")
def members(fmu_dir) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu_path("PidController", fmu_dir)) as z:
        return {info.filename: z.read(info) for info in z.infolist()}


@pytest.fixture
def private_tmp(tmp_path, monkeypatch) -> Path:
    """The temp folder the loader uses during the test; a test asserts it is empty at the end."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def write_fmu(path: Path, members: dict[str, bytes], extra: tuple[tuple[zipfile.ZipInfo, bytes], ...] = ()) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
        for info, data in extra:
            z.writestr(info, data)
    return path


def symlink(name: str, target: bytes = b"/etc/passwd") -> tuple[zipfile.ZipInfo, bytes]:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info, target


def _md(members, old: bytes, new: bytes) -> dict[str, bytes]:
    assert old in members[MD]
    return {**members, MD: members[MD].replace(old, new)}


def _without(members, prefix: str) -> dict[str, bytes]:
    return {name: data for name, data in members.items() if not name.startswith(prefix)}


def _declaring(path: Path, members, name: str, declared: int) -> Path:
    """An FMU whose central directory says ``name`` unpacks to ``declared`` bytes (what a bomb says of itself)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for member, data in members.items():
            z.writestr(member, data)
        z.writestr(name, b"\0" * 1000)
        z.filelist[-1].file_size = declared
    return path


MODEL_EXCHANGE = re.compile(rb"<CoSimulation [^>]*/>")
SHARED_LIBRARY = Path("/lib/x86_64-linux-gnu/libm.so.6")

#: id -> (the bad FMU from the good one's members, a part of the message)
CASES: dict[str, tuple[Callable[[Path, dict], Path], str]] = {
    "not_a_zip": (lambda p, m: (p.write_bytes(b"PK not really"), p)[1],
                  "bad.fmu: not a valid FMU: cannot read it as a zip archive: File is not a zip file"),
    "cut_short": (lambda p, m: (p.write_bytes(write_fmu(p, m).read_bytes()[:200_000]), p)[1],
                  "bad.fmu: not a valid FMU: cannot read it as a zip archive"),
    "no_model_description": (lambda p, m: write_fmu(p, _without(m, MD)),
                             "bad.fmu: not a valid FMU: no modelDescription.xml at the top of the archive"),
    "model_description_not_xml": (lambda p, m: write_fmu(p, {**m, MD: b"<fmiModelDescription"}),
                                  "bad.fmu: not a valid FMU: modelDescription.xml is not XML: unclosed token"),
    "model_description_broken_later": (lambda p, m: write_fmu(p, _md(m, b"</ModelVariables>", b"")),
                                       "bad.fmu: not a valid FMU: "),
    "no_guid": (lambda p, m: write_fmu(p, {**m, MD: re.sub(rb' guid="[^"]*"', b"", m[MD])}),
                "bad.fmu: not a valid FMU: modelDescription.xml gives no guid, which fmi2Instantiate needs"),
    "fmi_1": (lambda p, m: write_fmu(p, _md(m, b'fmiVersion="2.0"', b'fmiVersion="1.0"')),
              "bad.fmu: expected FMI 2.0, found FMI 1.0"),
    "fmi_3": (lambda p, m: write_fmu(p, _md(m, b'fmiVersion="2.0"', b'fmiVersion="3.0"')),
              "bad.fmu: expected FMI 2.0, found FMI 3.0"),
    "no_fmi_version": (lambda p, m: write_fmu(p, _md(m, b'fmiVersion="2.0" ', b"")),
                       "bad.fmu: expected FMI 2.0, found no fmiVersion"),
    "model_exchange_only": (lambda p, m: write_fmu(p, {**m, MD: MODEL_EXCHANGE.sub(
        b'<ModelExchange modelIdentifier="PidController"/>', m[MD])}),
        "bad.fmu: expected an FMI 2.0 co-simulation FMU, found model exchange only"),
    "no_binary_for_this_platform": (lambda p, m: write_fmu(p, _without(m, "binaries/linux64")),
                                    "bad.fmu: no binary for this platform: expected binaries/linux64/PidController.so;"
                                    " the FMU has binaries for win64 (PidController.dll)"),
    "no_binaries_at_all": (lambda p, m: write_fmu(p, _without(m, "binaries/")),
                           "bad.fmu: no binary for this platform: expected binaries/linux64/PidController.so;"
                           " the FMU has no binaries"),
    "misnamed_binary": (lambda p, m: write_fmu(p, {(n.replace("PidController.so", "Pid.so")): d for n, d in m.items()}),
                        "bad.fmu: no binary for this platform: expected binaries/linux64/PidController.so;"
                        " the FMU has binaries for linux64 (Pid.so, PidController_pythonfmu.so), win64 (PidController.dll)"),
    "binary_is_text": (lambda p, m: write_fmu(p, {**m, SO: b"not a shared library"}),
                       "bad.fmu: cannot load its binary binaries/linux64/PidController.so: file too short"),
    "binary_is_not_an_fmu": (lambda p, m: write_fmu(p, {**m, SO: SHARED_LIBRARY.read_bytes()}),
                             "bad.fmu: cannot load its binary binaries/linux64/PidController.so: "
                             "undefined symbol: fmi2"),
    "absolute_member": (lambda p, m: write_fmu(p, {**m, "/tmp/cosim_test_evil.txt": b"x"}),
                        "bad.fmu: refused: member '/tmp/cosim_test_evil.txt' is an absolute path; "
                        "an FMU holds only files and folders inside it"),
    "dotdot_member": (lambda p, m: write_fmu(p, {**m, "resources/../../evil.txt": b"x"}),
                      "bad.fmu: refused: member 'resources/../../evil.txt' has a '..' component"),
    "backslash_absolute_member": (lambda p, m: write_fmu(p, {**m, "\\evil.txt": b"x"}),
                                  "bad.fmu: refused: member '\\\\evil.txt' is an absolute path"),
    "drive_member": (lambda p, m: write_fmu(p, {**m, "C:/evil.txt": b"x"}),
                     "bad.fmu: refused: member 'C:/evil.txt' starts with a drive letter"),
    "symlink_member": (lambda p, m: write_fmu(p, m, (symlink("resources/link"),)),
                       "bad.fmu: refused: member 'resources/link' is a symbolic link"),
    "declares_2_GiB": (lambda p, m: _declaring(p, m, "resources/zeros.bin", 2048 * MiB),
                       "bad.fmu: refused: it unpacks to 2048.7 MiB, over the limit of 1024.0 MiB "
                       "(a scenario's limits.fmu_unpacked_bytes raises it)"),
}


def _scenario(folder: Path, fmu: Path) -> Path:
    path = folder / "one.yaml"
    path.write_text(f"duration: 0.01\nstep: 1.0e-3\nsystem:\n  instances:\n    - {{name: p, fmu: {fmu.name}}}\n")
    return path


def _bad(case: str, folder: Path, members) -> Path:
    build, _ = CASES[case]
    if case == "binary_is_not_an_fmu" and not SHARED_LIBRARY.is_file():
        pytest.skip(f"no {SHARED_LIBRARY} on this machine")
    return build(folder / "bad.fmu", members)


def _assert_refused(code: int, err: str, expected: str) -> None:
    assert code == 2, err
    assert err.startswith("error: ") and expected in err, err
    assert "Traceback" not in err


@pytest.mark.parametrize("case", CASES)
def test_cosim_run_refuses_a_bad_fmu_with_its_message(case, members, tmp_path, private_tmp, capsys):
    scenario = _scenario(tmp_path, _bad(case, tmp_path, members))
    code = cli.main(["run", str(scenario), "--out", str(tmp_path / "out")])
    _assert_refused(code, capsys.readouterr().err, CASES[case][1])
    assert not (tmp_path / "out").exists()
    assert list(private_tmp.iterdir()) == []
    assert not Path("/tmp/cosim_test_evil.txt").exists() and not (tmp_path.parent / "evil.txt").exists()


@pytest.mark.parametrize("case", CASES)
def test_cosim_check_refuses_a_bad_fmu_with_its_message(case, members, tmp_path, private_tmp, capsys):
    scenario = _scenario(tmp_path, _bad(case, tmp_path, members))
    code = cli.main(["check", str(scenario)])
    captured = capsys.readouterr()
    _assert_refused(code, captured.err, CASES[case][1])
    assert captured.out == ""
    assert list(private_tmp.iterdir()) == []


def test_the_good_fmu_still_runs_and_leaves_no_temp_folder(members, tmp_path, private_tmp, capsys):
    scenario = _scenario(tmp_path, write_fmu(tmp_path / "good.fmu", members))
    assert cli.main(["run", str(scenario), "--out", str(tmp_path / "out")]) == 0, capsys.readouterr().err
    assert (tmp_path / "out" / "timeseries.csv").is_file()
    assert list(private_tmp.iterdir()) == []


def test_a_failed_binary_load_leaves_the_working_directory_where_it_was(members, tmp_path, private_tmp):
    bad = write_fmu(tmp_path / "bad.fmu", {**members, SO: b"not a shared library"})
    before = os.getcwd()
    loader = FmuLoader()
    with pytest.raises(FmuError, match="cannot load its binary"):
        loader.open(InstanceSpec("p", bad))
    loader.close()
    assert os.getcwd() == before


def test_a_real_zip_bomb_is_refused_before_anything_is_extracted(members, tmp_path, private_tmp):
    bomb = tmp_path / "bomb.fmu"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name, data in members.items():
            z.writestr(name, data)
        with z.open("resources/zeros.bin", "w") as sink:
            for _ in range(64):
                sink.write(bytes(MiB))
    assert bomb.stat().st_size < 2 * MiB
    loader = FmuLoader(max_unpacked_bytes=16 * MiB)
    with pytest.raises(FmuError) as refused:
        loader.open(InstanceSpec("p", bomb))
    assert str(refused.value) == (f"{bomb}: refused: it unpacks to 64.7 MiB, over the limit of 16.0 MiB "
                                  "(a scenario's limits.fmu_unpacked_bytes raises it)")
    assert list(private_tmp.iterdir()) == []             # the loader's folder went with the failure
    assert FmuLoader(max_unpacked_bytes=128 * MiB).open(InstanceSpec("p", bomb)).archive.unzip_dir.is_dir()


def test_the_default_limit_is_one_gib(members, tmp_path, private_tmp):
    assert zip_safety.DEFAULT_MAX_UNPACKED_BYTES == 1024 * MiB
    size = sum(len(d) for d in members.values()) + 1000
    at = _declaring(tmp_path / "at.fmu", members, "resources/zeros.bin", 1024 * MiB - size + 1000)
    archive = FmuArchive.open(at, private_tmp)     # declared exactly at the limit: extracted
    assert (archive.unzip_dir / "resources" / "zeros.bin").stat().st_size == 1000
    over = _declaring(tmp_path / "over.fmu", members, "resources/zeros.bin", 1024 * MiB - size + 1001)
    with pytest.raises(FmuError, match=r"unpacks to 1024\.0 MiB, over the limit of 1024\.0 MiB"):
        FmuArchive.open(over, private_tmp)


def test_a_header_that_understates_the_size_is_caught_while_extracting(members, tmp_path, private_tmp):
    liar = tmp_path / "liar.fmu"
    with zipfile.ZipFile(liar, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
        z.writestr("resources/zeros.bin", bytes(8 * MiB))
        z.filelist[-1].file_size = 1000
    with pytest.raises(FmuError, match=r"liar.fmu: not a valid FMU: member 'resources/zeros.bin' cannot be read: "
                                       r"Bad CRC-32"):
        FmuArchive.open(liar, private_tmp, max_unpacked_bytes=4 * MiB)
    assert list(private_tmp.iterdir()) == []


def test_extraction_stops_once_it_has_written_more_than_the_limit(members, tmp_path):
    fmu = write_fmu(tmp_path / "big.fmu", {**members, "resources/zeros.bin": bytes(4 * MiB)})
    target = tmp_path / "out"
    target.mkdir()
    with zipfile.ZipFile(fmu) as archive, pytest.raises(FmuError, match=r"big.fmu: refused: it unpacks to more "
                                                                         r"than 2.0 MiB \(limits.fmu_unpacked_bytes\)"):
        zip_safety.extract(fmu, archive, target, 2 * MiB)
    written = sum(p.stat().st_size for p in target.rglob("*") if p.is_file())
    assert written <= 2 * MiB


def test_a_safe_extraction_keeps_every_member_inside_its_folder(members, tmp_path):
    fmu = write_fmu(tmp_path / "good.fmu", {**members, "./resources/dotted.txt": b"ok", "resources/empty/": b""})
    archive = FmuArchive.open(fmu, tmp_path)
    assert (archive.unzip_dir / "resources" / "dotted.txt").read_bytes() == b"ok"
    assert (archive.unzip_dir / "resources" / "empty").is_dir()
    assert (archive.unzip_dir / SO).read_bytes() == members[SO]
    assert archive.binary == SO


def test_an_execution_that_fails_halfway_through_opening_leaves_no_folder(members, fmu_dir, tmp_path, private_tmp):
    good = fmu_path("PidController", fmu_dir)
    bad = write_fmu(tmp_path / "bad.fmu", {**members, SO: b"not a shared library"})
    system = SystemSpec((InstanceSpec("good", good), InstanceSpec("bad", bad)), (), ())
    with pytest.raises(FmuError, match="cannot load its binary"):
        with Execution(system, 1e-3, Jacobi()):
            pass
    assert list(private_tmp.iterdir()) == []
    execution = Execution(system, 1e-3, Jacobi())
    with pytest.raises(FmuError, match="cannot load its binary"):
        execution.initialize()                   # without `with`, too
    assert list(private_tmp.iterdir()) == []
