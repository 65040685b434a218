"""The command line under faults: signals, unwritable outputs, a full disk, crashes in
``check``, concurrent writers. Nothing is lost, nothing is half written, no traceback."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

import biped_dcm.cli_run as cli_run
from biped_dcm.backends.lip import LipBackend
from biped_dcm.cli import main

ROOT = Path(__file__).resolve().parents[1]
FIG10 = ROOT / "scenarios" / "paper_fig10_push_tracking.toml"
GOOD = """
name = "t"
[plan]
footsteps = [[0.0, 0.0], [0.25, 0.3], [0.5, 0.0]]
[sim]
settle = 0.2
"""


def _write(folder: Path, text: str, name: str = "s.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(text)
    return p


def _strict(path: Path) -> dict:
    return json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict {c}"))


def _rrd_chunks(path: Path) -> int:
    """Chunks in a recording; raises if it is not a complete, readable .rrd."""
    return sum(1 for _ in RrdReader(path).stream().collect().stream().to_chunks())


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if anything is simulated."""
    import biped_dcm.loop

    def forbidden(*a, **k):
        raise AssertionError("simulated although an output was unusable")

    monkeypatch.setattr(biped_dcm.loop, "run_scenario", forbidden)


# ----------------------------------------------------------------------------- signals


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_signal_in_the_loop_keeps_results_and_recording(tmp_path, capsys, monkeypatch, sig):
    """SIGTERM, SIGHUP and SIGINT in the loop: exit 128 + signal, results JSON with
    ``interrupted``, and a closed, readable .rrd with the ticks up to it."""
    original = LipBackend.advance

    def advance(self, zmp, push_force):
        if self.tick == 2500:
            os.kill(os.getpid(), sig)
        original(self, zmp, push_force)

    monkeypatch.setattr(LipBackend, "advance", advance)
    assert main(["run", str(FIG10), "--out", str(tmp_path), "--quiet"]) == 128 + sig
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and signal.Signals(sig).name in err, err
    result = _strict(tmp_path / "paper_fig10_push_tracking.json")
    assert result["interrupted"] is True and result["passed"] is False
    assert 2.4 < result["sim_time"] < 2.6
    assert _rrd_chunks(tmp_path / "paper_fig10_push_tracking.rrd") > 2
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "paper_fig10_push_tracking.json",
        "paper_fig10_push_tracking.rrd",
    ]


def test_signal_during_the_set_up_still_writes_results(tmp_path, capsys, monkeypatch):
    """SIGTERM while the backend is being built (the robot's kernels and weight shift
    happen there): exit 143, results JSON of an empty run, a readable .rrd."""
    original = LipBackend.__init__

    def init(self, scenario, plan):
        os.kill(os.getpid(), signal.SIGTERM)
        original(self, scenario, plan)

    monkeypatch.setattr(LipBackend, "__init__", init)
    assert main(["run", str(FIG10), "--out", str(tmp_path), "--quiet"]) == 143
    result = _strict(tmp_path / "paper_fig10_push_tracking.json")
    assert result["interrupted"] is True and result["sim_time"] == 0.0
    assert result["recording"] == str(tmp_path / "paper_fig10_push_tracking.rrd")
    assert _rrd_chunks(tmp_path / "paper_fig10_push_tracking.rrd") >= 1


def test_signal_during_the_imports_is_held_then_handled(tmp_path, capsys, monkeypatch):
    """A signal that arrives while the run imports its modules waits until they are
    loaded (a half-imported module would break what follows), then stops the run the
    same way: exit 129, results JSON, a readable .rrd."""
    release = cli_run.release_signals

    def release_after_a_signal(mask=None):
        os.kill(os.getpid(), signal.SIGHUP)  # held: the handler must not run here
        release(mask)

    monkeypatch.setattr(cli_run, "release_signals", release_after_a_signal)
    assert main(["run", str(FIG10), "--out", str(tmp_path), "--quiet"]) == 129
    result = _strict(tmp_path / "paper_fig10_push_tracking.json")
    assert result["interrupted"] is True and result["sim_time"] == 0.0
    assert _rrd_chunks(tmp_path / "paper_fig10_push_tracking.rrd") >= 1


def test_sigterm_to_the_console_script(tmp_path):
    """The installed command, sent SIGTERM while it simulates: exit 143, strict results
    JSON with ``interrupted``, a readable recording, no temporary file left."""
    long_run = _write(tmp_path, GOOD.replace("settle = 0.2", "settle = 60.0"), "long.toml")
    out = tmp_path / "out"
    exe = Path(sys.executable).with_name("biped-dcm")
    proc = subprocess.Popen(
        [str(exe), "run", str(long_run), "--out", str(out), "--quiet"],
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60

    def flushed() -> bool:  # the recording has had its first flush: the loop runs
        return any(p.stat().st_size > 100_000 for p in out.glob(".t.rrd.*"))

    while not flushed() and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 143, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    result = _strict(out / "t.json")
    assert result["interrupted"] is True and 0.0 < result["sim_time"] < 62.0
    assert _rrd_chunks(out / "t.rrd") > 1
    assert sorted(p.name for p in out.iterdir()) == ["t.json", "t.rrd"]


# ----------------------------------------------------------------------------- outputs


def test_out_that_is_a_file_is_refused_before_simulating(tmp_path, capsys, no_simulation):
    """``--out`` naming an existing file: exit 2, one line, nothing simulated."""
    path = _write(tmp_path, GOOD)
    (tmp_path / "afile").write_text("x")
    assert main(["run", str(path), "--out", str(tmp_path / "afile"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "is a file, not a folder" in err, err


def test_json_that_is_a_folder_is_refused_before_simulating(tmp_path, capsys, no_simulation):
    """``--json`` naming a folder: exit 2, one line, nothing simulated."""
    path = _write(tmp_path, GOOD)
    assert main(["run", str(path), "--json", str(tmp_path), "--no-rrd"]) == 2
    assert "is a folder, not a file" in capsys.readouterr().err


def test_out_that_cannot_be_created_is_refused(tmp_path, capsys, no_simulation):
    """An ``--out`` that cannot be made (here under /proc, where even root cannot):
    exit 2 saying why."""
    path = _write(tmp_path, GOOD)
    assert main(["run", str(path), "--out", "/proc/biped-dcm-test/x", "--quiet"]) == 2
    assert "cannot create" in capsys.readouterr().err


def test_read_only_folder_is_refused(tmp_path, capsys, monkeypatch, no_simulation):
    """A folder that cannot be written in (read-only, or not ours): exit 2, nothing run.
    The probe write is made to fail as a read-only mount would (root ignores modes)."""
    import tempfile

    def read_only(*a, **k):
        raise OSError(errno.EROFS, "Read-only file system")

    path = _write(tmp_path, GOOD)
    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "Read-only file system" in capsys.readouterr().err


def test_a_disk_without_room_is_refused(tmp_path, capsys, monkeypatch, no_simulation):
    """Less free space than the run's outputs need: exit 2 before simulating."""
    import shutil

    path = _write(tmp_path, GOOD)
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage._replace(free=10_000))
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "MB free" in capsys.readouterr().err


def test_disk_full_while_writing_leaves_no_half_file(tmp_path, capsys, monkeypatch):
    """The disk filling up as the results are written: exit 3, one line, and no 0-byte or
    partial JSON: an older results file there stays whole."""
    import biped_dcm.results as results

    path = _write(tmp_path, GOOD)
    dest = tmp_path / "r.json"
    dest.write_text('{"old": true}\n')

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(results.os, "fsync", full)
    assert main(["run", str(path), "--json", str(dest), "--no-rrd", "--quiet"]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "No space left on device" in err, err
    assert json.loads(dest.read_text()) == {"old": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json", "s.toml"]


def test_recording_that_cannot_be_written_is_exit_3_and_removed(tmp_path, capsys, monkeypatch):
    """Rerun's file writer failing (as on a full disk) mid-run: exit 3, one line, and the
    unfinished recording is removed rather than left unreadable."""
    from biped_dcm.recording import recorder

    path = _write(tmp_path, GOOD.replace("settle = 0.2", "settle = 3.0"))
    original = recorder.Recorder._flush

    def failing(self, upto, wait):
        if upto > 0:
            raise RuntimeError("File-writer thread shut down prematurely")
        original(self, upto, wait)

    monkeypatch.setattr(recorder.Recorder, "_flush", failing)
    out = tmp_path / "o"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "t.rrd" in err, err
    assert list(out.iterdir()) == []


def test_two_runs_writing_the_same_recording_leave_a_whole_one(tmp_path):
    """Two processes writing one ``--rrd`` at once: the file left is one whole recording."""
    exe = Path(sys.executable).with_name("biped-dcm")
    rrd = tmp_path / "same.rrd"
    procs = [
        subprocess.Popen(
            [str(exe), "run", str(FIG10), "--rrd", str(rrd), "--json", str(tmp_path / f"{i}.json")]
            + ["--quiet"]
        )
        for i in range(2)
    ]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    assert _rrd_chunks(rrd) > 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["0.json", "1.json", "same.rrd"]


def test_a_set_up_the_solver_cannot_do_is_exit_3_naming_the_file(tmp_path, capsys, monkeypatch):
    """A solver failure before the first tick (the robot's weight shift, say) after the
    input was validated: exit 3, one line naming the scenario file, no results left."""
    from biped_dcm.errors import IKError

    def fails(self, scenario, plan):
        raise IKError("com", 0.01, detail="test")

    path = _write(tmp_path, GOOD)
    monkeypatch.setattr(LipBackend, "__init__", fails)
    out = tmp_path / "o"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and "IK did not converge" in err
    assert list(out.iterdir()) == []


# ----------------------------------------------------------------------------- check


def test_check_reports_bad_and_crashed_scenarios_as_rows_and_runs_the_rest(
    tmp_path, capsys, monkeypatch
):
    """``check``: an invalid file and a scenario that crashes become error rows in the
    table and the JUnit file, the others still run; exit 2 for invalid input, 3 when a
    run crashed, 1 for a failed expectation."""
    suite = tmp_path / "suite"
    _write(suite, GOOD, "a_good.toml")
    _write(suite, "bogus = 1\n" + GOOD, "b_bad.toml")
    _write(suite, GOOD + "\n[expect]\noutcome = 'fall'\n", "c_fails.toml")
    junit = tmp_path / "j.xml"
    assert main(["check", str(suite), "--junit", str(junit), "--jobs", "1"]) == 2
    out = capsys.readouterr().out
    assert "PASS" in out and "ERROR" in out and "FAIL" in out and "b_bad.toml: bogus:" in out
    root = ET.parse(junit).getroot()
    assert (root.get("tests"), root.get("errors"), root.get("failures")) == ("3", "1", "1")

    real = cli_run.run_one

    def crash_on_c(path, *a, **k):
        if path.endswith("c_fails.toml"):
            raise ZeroDivisionError("a bug")
        return real(path, *a, **k)

    monkeypatch.setattr(cli_run, "run_one", crash_on_c)
    (suite / "b_bad.toml").unlink()
    assert main(["check", str(suite), "--junit", str(junit), "--jobs", "1"]) == 3
    out = capsys.readouterr().out
    assert "CRASH" in out and "PASS" in out and "ZeroDivisionError: a bug" in out
    root = ET.parse(junit).getroot()
    assert (root.get("tests"), root.get("errors")) == ("2", "1")
    monkeypatch.setattr(cli_run, "run_one", real)
    assert main(["check", str(suite), "--jobs", "1"]) == 1


@pytest.mark.parametrize("jobs", ["0", "-2"])
def test_check_rejects_jobs_below_one(tmp_path, capsys, jobs):
    """``check --jobs`` 0 or negative: exit 2 with one line."""
    _write(tmp_path, GOOD)
    assert main(["check", str(tmp_path), "--jobs", jobs]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--jobs" in err


def test_check_survives_symlink_loops(tmp_path, capsys):
    """A folder link pointing back up and a self-referencing ``*.toml`` link: the folder
    loop is not followed, the looping file is an error row, nothing is a traceback."""
    suite = tmp_path / "suite"
    _write(suite, GOOD, "a.toml")
    (suite / "sub").mkdir()
    (suite / "sub" / "up").symlink_to(suite)
    (suite / "loop.toml").symlink_to(suite / "loop.toml")
    assert main(["check", str(suite), "--jobs", "1"]) == 2
    out = capsys.readouterr().out
    assert "loop.toml: (file): cannot read file" in out and "1/2 scenarios passed" in out


def test_check_stopped_by_sigterm_stops_its_workers(tmp_path, capsys):
    """SIGTERM to a parallel ``check``: exit 143 and no worker process is left running
    its scenario."""
    import multiprocessing
    import threading

    suite = tmp_path / "suite"
    for i in range(3):
        _write(suite, GOOD.replace("settle = 0.2", "settle = 60.0"), f"s{i}.toml")
    timer = threading.Timer(2.0, os.kill, (os.getpid(), signal.SIGTERM))
    timer.start()
    try:
        assert main(["check", str(suite), "--jobs", "2"]) == 143
    finally:
        timer.cancel()
    deadline = time.monotonic() + 10
    while multiprocessing.active_children() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert multiprocessing.active_children() == []
    assert "interrupted (SIGTERM)" in capsys.readouterr().err
