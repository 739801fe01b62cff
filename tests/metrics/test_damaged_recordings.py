"""Damaged and misnamed recordings: read up to the damage, one warning, nothing read is lost.

The logs are python-can's own test data (from its sdist, fetched once into pytest's cache)
and hydrahil's recordings in every format. Each is cut at many byte positions, as a
logger killed mid-write leaves it; ``hydrahil analyze`` must then print its analysis, no
traceback, and one ``warning:`` line naming the file and the position, and every frame
before the cut must be read exactly as python-can reads the undamaged part.
"""
from __future__ import annotations

import contextlib
import io
import json
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import can
import pytest
from sdist_files import sdist_files

from hydrahil.cli import main
from hydrahil.metrics.log_files import LogFile

NEWLINE = b"\n"
SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc")
#: python-can test logs: every suffix its LogReader reads, and gzip-compressed ones.
_PYTHON_CAN_SUFFIXES = (".asc", ".blf", ".csv", ".log", ".trc", ".gz")


@pytest.fixture(scope="session")
def python_can_logs(pytestconfig) -> list[Path]:
    """The recordings in the installed python-can version's sdist (test/data)."""
    data = sdist_files(pytestconfig, "python-can", can.__version__,
                       keep=lambda name: (Path(name).parts[1:3] == ("test", "data")
                                          and name.endswith(_PYTHON_CAN_SUFFIXES)),
                       name_of=lambda name: Path(name).name)
    logs = sorted(p for p in data.iterdir() if p.name.endswith(_PYTHON_CAN_SUFFIXES))
    assert len(logs) >= 20, logs
    return logs


@pytest.fixture(scope="session")
def own_recordings(tmp_path_factory) -> dict[str, Path]:
    """A 0.2 s virtual-clock demo recorded in each format, by suffix."""
    folder = tmp_path_factory.mktemp("own")
    recordings = {}
    for suffix in SUFFIXES:
        path = folder / f"demo{suffix}"
        run = subprocess.run([sys.executable, "-m", "hydrahil", "demo", "--clock", "virtual", "--duration", "0.2",
                              "--log", str(path), "--plot", "none"], capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        recordings[suffix] = path
    return recordings


def _strict(constant):
    raise ValueError(f"not strict JSON: {constant}")


def analyze_cli(path: Path) -> tuple[dict | None, list[str], str | None]:
    """``hydrahil analyze PATH --json`` in this process: summary, stderr lines, traceback text."""
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["analyze", str(path), "--json"])
    except BaseException as exc:
        return None, err.getvalue().splitlines(), f"{type(exc).__name__}: {exc}"
    if code != 0:
        return None, err.getvalue().splitlines(), f"exit {code}"
    return json.loads(out.getvalue(), parse_constant=_strict), err.getvalue().splitlines(), None


def frame_key(msg: can.Message) -> tuple:
    return (msg.timestamp, msg.arbitration_id, msg.is_extended_id, bytes(msg.data), msg.is_error_frame,
            msg.is_remote_frame)


def python_can_frames(path: Path) -> list[tuple]:
    """What python-can reads from ``path`` (by its suffix) before it stops or fails."""
    frames = []
    with contextlib.suppress(Exception):
        for msg in can.LogReader(path):
            frames.append(frame_key(msg))
    return frames


def blf_clean_ends(content: bytes) -> set[int]:
    """Byte offsets at which a BLF file ends between two objects (a cut there loses nothing)."""
    header_size = struct.unpack_from("<4sI", content)[1]
    ends, position = {header_size}, header_size
    while position + 16 <= len(content):
        size = struct.unpack_from("<4sHHII", content, position)[3]
        position += size + size % 4
        ends.add(position)
    return ends


def cuts(size: int, count: int) -> list[int]:
    """``count`` byte positions spread evenly inside a file of ``size`` bytes."""
    return sorted({size * k // (count + 1) for k in range(1, count + 1)} - {0, size})


def check_cut(original: Path, position: int, folder: Path) -> list[str]:
    """What is wrong with analysing ``original`` cut at byte ``position`` (empty: nothing)."""
    content = original.read_bytes()
    suffix = "".join(original.suffixes[-2:]) if original.suffix == ".gz" else original.suffix
    cut = folder / f"{original.name.split('.')[0]}-cut{position}{suffix}"
    cut.write_bytes(content[:position])
    where = f"{original.name} cut at byte {position}"
    summary, stderr, traceback = analyze_cli(cut)
    if traceback is not None:
        return [f"{where}: {traceback}; stderr {stderr}"]
    problems = []
    warnings = [line for line in stderr if line.startswith("warning:")]
    if len(warnings) != len(stderr):
        problems.append(f"{where}: stderr holds more than warnings: {stderr}")
    ours = [frame_key(msg) for msg in LogFile(cut)]
    whole = python_can_frames(original)
    if original.suffix == ".blf":
        damaged = position not in blf_clean_ends(content)
        wanted_position = "byte "
        clean = folder / f"clean{position}.blf"  # the objects wholly before the cut
        clean.write_bytes(content[:max((e for e in blf_clean_ends(content) if e <= position), default=0)])
        before = python_can_frames(clean)
        if ours != whole[:len(ours)] or len(ours) < len(before):
            problems.append(f"{where}: read {len(ours)} frames, not a prefix of the file's or fewer than the "
                            f"{len(before)} in its whole objects")
    elif original.suffix == ".gz":
        damaged, wanted_position = True, "line "  # the compressed stream has no end
        if ours != whole[:len(ours)]:
            problems.append(f"{where}: the {len(ours)} frames read are not the file's first ones")
    else:
        damaged = content[position - 1:position] != NEWLINE
        wanted_position = f"line {content.count(NEWLINE, 0, position) + 1}"
        clean = folder / f"clean{position}{suffix}"  # the lines wholly before the cut
        clean.write_bytes(content[:content.rfind(NEWLINE, 0, position) + 1])
        before = python_can_frames(clean)
        if ours not in (before, whole[:len(before) + 1]):
            problems.append(f"{where}: read {len(ours)} frames, python-can reads {len(before)} from the whole lines "
                            f"before the cut")
    if damaged and len(warnings) != 1:
        problems.append(f"{where}: {len(warnings)} warnings, wanted one: {stderr}")
    if len(warnings) > 1:
        problems.append(f"{where}: more than one warning: {warnings}")
    for line in warnings[:1]:
        if str(cut) not in line or (damaged and wanted_position not in line):
            problems.append(f"{where}: the warning names no file or no {wanted_position!r}: {line}")
        if summary["damage"] != line.removeprefix("warning: "):
            problems.append(f"{where}: JSON damage {summary['damage']!r} is not the warning")
    data_frames = sum(1 for key in ours if not key[4] and not key[5])
    if summary["frames"] + summary["duplicate_frames"] != data_frames:
        problems.append(f"{where}: analyze counts {summary['frames']} + {summary['duplicate_frames']} frames, "
                        f"{data_frames} read")
    return problems


def _check_all(logs, count: int, folder: Path) -> tuple[int, list[str]]:
    problems, checked = [], 0
    for log in logs:
        for position in cuts(log.stat().st_size, count):
            problems += check_cut(log, position, folder)
            checked += 1
    return checked, problems


@pytest.mark.slow
def test_python_can_logs_cut_short_read_up_to_the_cut(python_can_logs, tmp_path):
    checked, problems = _check_all(python_can_logs, 16, tmp_path)
    assert checked > 300
    assert not problems, f"{len(problems)} of {checked} cuts:\n" + "\n".join(problems[:20])


@pytest.mark.slow
def test_own_recordings_cut_short_read_up_to_the_cut(own_recordings, tmp_path):
    checked, problems = _check_all(own_recordings.values(), 40, tmp_path)
    assert checked == 40 * len(SUFFIXES)
    assert not problems, f"{len(problems)} of {checked} cuts:\n" + "\n".join(problems[:20])


def test_undamaged_logs_read_as_python_can_reads_them(python_can_logs, own_recordings):
    for log in [*python_can_logs, *own_recordings.values()]:
        reading = LogFile(log)
        frames = [frame_key(msg) for msg in reading]
        assert frames == python_can_frames(log), log.name
        last_line_open = log.suffix != ".blf" and not log.read_bytes().endswith(b"\n") and log.suffix != ".gz"
        assert (reading.damage() is not None) == last_line_open, (log.name, reading.damage())


@pytest.mark.parametrize("real", SUFFIXES)
def test_a_recording_under_a_wrong_suffix_reads_by_its_content(own_recordings, tmp_path, real):
    wanted, _, _ = analyze_cli(own_recordings[real])
    for suffix in [s for s in SUFFIXES if s != real] + [".txt"]:
        misnamed = tmp_path / f"demo{suffix}"
        shutil.copyfile(own_recordings[real], misnamed)
        summary, stderr, traceback = analyze_cli(misnamed)
        assert traceback is None and stderr == [], (suffix, traceback, stderr)
        assert summary["format"] == real[1:]
        assert {k: v for k, v in summary.items() if k != "log"} == {k: v for k, v in wanted.items() if k != "log"}


def test_python_can_logs_under_a_wrong_suffix_read_by_their_content(python_can_logs, tmp_path):
    for log in python_can_logs:
        if log.suffix == ".gz":
            continue
        misnamed = tmp_path / (log.stem + (".asc" if log.suffix != ".asc" else ".log"))
        shutil.copyfile(log, misnamed)
        assert [frame_key(m) for m in LogFile(misnamed)] == [frame_key(m) for m in LogFile(log)], log.name


@pytest.mark.parametrize("content", [b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", b"hello world\nsecond line\n"],
                         ids=["binary", "text"])
@pytest.mark.parametrize("suffix", [".log", ".asc", ".trc", ".csv", ".data"])
def test_content_of_no_known_format_is_one_error_line(tmp_path, content, suffix):
    path = tmp_path / f"other{suffix}"
    path.write_bytes(content)
    result = subprocess.run([sys.executable, "-m", "hydrahil", "analyze", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and result.stdout == ""   # a bad input file, like any bad value
    (line,) = result.stderr.splitlines()
    assert line.startswith("error: ") and str(path) in line and "looks like" in line, line
    assert ("binary data" if content.startswith(b"\x89") else "text starting 'hello world'") in line


def _candump_line(msg: can.Message, stamp: str | None) -> str:
    """``msg`` as candump prints it by default (can-utils lib.c, classic CAN)."""
    ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    data = " ".join(f"{byte:02X}" for byte in msg.data)
    return f" {'' if stamp is None else f'({stamp}) '} {msg.channel}  {ident}   [{msg.dlc}]  {data}\n"


@pytest.mark.parametrize("option", ["", "-t z", "-t a"])
def test_candump_default_output_reads_like_its_log_form(own_recordings, tmp_path, option):
    stamps = {"": lambda t: None, "-t z": lambda t: f"{t:010.6f}", "-t a": lambda t: f"{t + 1.7e9:.6f}"}[option]
    text = tmp_path / "candump.txt"
    text.write_text("".join(_candump_line(m, stamps(m.timestamp)) for m in can.LogReader(own_recordings[".log"])))
    wanted, _, _ = analyze_cli(own_recordings[".log"])
    summary, stderr, traceback = analyze_cli(text)
    assert traceback is None and stderr == [] and summary["format"] == "candump"
    for key in ("frames", "rejected", "lost", "foreign_frames"):
        assert summary[key] == wanted[key]
    reaction, wanted_reaction = summary["controller_reaction_us"], wanted["controller_reaction_us"]
    if option:
        assert reaction["n"] == wanted_reaction["n"] > 100
        assert reaction["p50"] == pytest.approx(wanted_reaction["p50"], abs=0.5)
    else:  # no times: no timing figures, null in JSON
        assert reaction["n"] == 0 and reaction["p50"] is None


def test_compressed_log_cut_short_warns_once(own_recordings, tmp_path):
    import gzip

    packed = gzip.compress(own_recordings[".asc"].read_bytes())
    cut = tmp_path / "demo.asc.gz"
    cut.write_bytes(packed[:len(packed) * 2 // 3])
    summary, stderr, traceback = analyze_cli(cut)
    assert traceback is None and len(stderr) == 1 and "compressed data ends early" in stderr[0]
    assert 0 < summary["frames"] < 638
