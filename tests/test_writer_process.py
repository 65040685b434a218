"""Rerun in a process of its own: the same recording as in process, errors reported,
and a ``biped-dcm run`` that never imports rerun itself."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_recording import read_rrd

from biped_dcm.backends.mujoco_view import robot_geometry
from biped_dcm.recording import Recorder
from biped_dcm.recording.writer_process import WriterProcess, prestart, take

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def writer():
    w = WriterProcess()
    yield w
    w.close()


def _record(path: Path, model, writer) -> None:
    """Every kind of channel, events, the static drawings and the layout, sent at fixed
    tick counts (flush_every: no wall-clock pacing) so that two recordings can match."""
    n = 250
    rec = Recorder(path, n, 0.001, flush_every=97, writer=writer)
    rec.use_standard_layout(extra_3d=True)
    rec.log_robot(robot_geometry(model))
    rec.log_static_scenario({"name": "probe", "pushes": []}, "[sim]\nduration = 0.25\n")
    rec.log_static_footprints(np.array([[0.0, 0.1], [0.2, -0.1]]), 0.22, 0.12)
    rec.log_static_path("world/dcm/planned_path", np.array([[0.0, 0.0], [0.2, 0.05]]), (1, 2, 3))
    rng = np.random.default_rng(7)
    scalars = rec.channel("plots/dcm_x", 2, names=["planned", "measured"])
    points = rec.channel("world/dcm/measured", 3, "points3d")
    arrows = rec.channel("world/push", 6, "arrows3d")
    strip = rec.channel("world/support", 12, "strip3d")
    poses = rec.channel("world/robot", 14, "transforms", names=["pelvis", "torso"], every=10)
    square = np.array([[0, 0, 0], [0.2, 0, 0], [0.2, 0.1, 0], [0, 0.1, 0]], dtype=float)
    for k in range(n):
        scalars[k] = rng.normal(size=2)
        points[k] = rng.normal(size=3)
        arrows[k] = [0, 0, 0, 1.0, 0, 0] if 50 <= k < 60 else [0, 0, 0, 0, 0, 0]
        strip[k] = (square + (0.1 if k >= 120 else 0.0)).ravel()
        q = rng.normal(size=4)
        poses[k] = np.tile(np.concatenate([rng.normal(size=3), q / np.linalg.norm(q)]), 2)
        if k in (0, 55, 180):
            rec.event(k * 0.001, f"event at tick {k}", "WARN" if k == 55 else "INFO")
        rec.maybe_flush(k + 1)
    rec.close(n)


def _content(path: Path) -> dict[str, list[dict]]:
    """The recording's rows, less what differs between any two recordings (row ids, the
    recording's start time)."""
    rows = read_rrd(path)
    rows.pop("/__properties", None)
    return {
        entity: [{k: v for k, v in r.items() if k != "rerun.controls.RowId"} for r in rs]
        for entity, rs in rows.items()
    }


def test_a_writer_process_writes_what_an_in_process_writer_writes(tmp_path, mj_scene, writer):
    """Entity by entity, row by row, the two recordings of the same calls are equal; the
    writer process serves one recording after another."""
    _record(tmp_path / "here.rrd", mj_scene, None)
    for k in range(2):
        _record(tmp_path / f"there{k}.rrd", mj_scene, writer)
    here = _content(tmp_path / "here.rrd")
    assert len(here) > 20 and "/world/robot/pelvis" in here and "/events" in here
    for k in range(2):
        there = _content(tmp_path / f"there{k}.rrd")
        assert there.keys() == here.keys()
        for entity, rows in here.items():
            assert there[entity] == rows, entity


def test_an_error_in_the_writer_process_is_raised_by_the_next_call_that_waits(writer, tmp_path):
    """A call that does not wait cannot fail at once: its error (here rows of a channel
    never described) comes with the next flush that waits, and the process goes on."""
    writer.open(str(tmp_path / "bad.rrd"))
    writer.rows(41, np.zeros((3, 1)), np.arange(3).astype("timedelta64[ns]"))
    writer.flush(False)  # does not wait: nothing raised yet
    with pytest.raises(RuntimeError, match="KeyError: 41"):
        writer.flush(True)
    writer.flush(True)  # reported once; the process still serves
    writer.disconnect()


def test_a_writer_process_that_died_is_a_write_error_naming_the_file(tmp_path):
    """The recorder reports a writer process that is gone as it reports a disk that is
    full: an OSError naming the recording, and no partial file left behind."""
    w = WriterProcess()
    path = tmp_path / "lost.rrd"
    rec = Recorder(path, 10, 0.001, writer=w)
    ch = rec.channel("plots/x", 1)
    ch[:] = 1.0
    w._child.kill()
    w._child.wait()
    with pytest.raises(OSError, match="lost.rrd"):
        rec.close(10)
    assert not path.exists() and not rec.partial_path.exists()


def test_biped_dcm_run_imports_rerun_only_in_its_writer_process(tmp_path):
    """``biped-dcm run`` hands Rerun to a process of its own: the run's own process never
    imports it, and the recording is whole all the same."""
    scenario = ROOT / "scenarios" / "paper_fig10_push_tracking.toml"
    probe = (
        "import sys; from biped_dcm.cli import main; "
        f"rc = main(['run', {str(scenario)!r}, '--out', {str(tmp_path)!r}, '--quiet']); "
        "print(rc, 'rerun' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout
    assert out.split() == ["0", "False"]
    result = json.loads((tmp_path / "paper_fig10_push_tracking.json").read_text())
    rows = read_rrd(Path(result["recording"]))
    measured = [r for r in rows["/plots/dcm_x"] if r.get("sim_time") is not None]
    assert len(measured) == 7001  # every tick of the 7 s run


def test_a_forked_process_does_not_take_its_parents_writer_process():
    """``check``'s workers are forked from a process that may have started a writer
    process (a ``run`` before, in the same interpreter): they write in process instead
    of on a copy of its pipes with no thread serving them (which hung)."""
    prestart()
    assert take() is not None and take() is take()
    pid = os.fork()
    if pid == 0:
        os._exit(0 if take() is None else 1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0


def test_a_writer_process_that_failed_says_why():
    """A child that dies of an error (here of bytes that are no message) is reported with
    its exit code and the last line it wrote (the exception), not only "it ended"."""
    w = WriterProcess()
    w._child.stdin.write(struct.pack("<Q", 3) + b"abc")
    w._child.stdin.flush()
    with pytest.raises(RuntimeError, match=r"exit code 1\): .*Unpickling"):
        w.flush(True)


def test_a_run_whose_writer_process_dies_is_exit_3_naming_the_recording(
    tmp_path, capsys, monkeypatch
):
    """The writer process killed mid-run: ``biped-dcm run`` exits 3 with one line naming
    the recording, leaves no partial file, and the next run starts a new writer."""
    from biped_dcm.cli import main
    from biped_dcm.recording import recorder

    scenario = ROOT / "scenarios" / "paper_fig10_push_tracking.toml"
    original = recorder.Recorder.maybe_flush

    def kill_then_flush(self, tick):
        if tick >= 3000 and self._w.alive:
            self._w._child.kill()
            self._w._child.wait()
        original(self, tick)

    monkeypatch.setattr(recorder.Recorder, "maybe_flush", kill_then_flush)
    monkeypatch.setattr(recorder.Recorder, "__init__", _pace(recorder.Recorder.__init__))
    out = tmp_path / "o"
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "paper_fig10_push_tracking.rrd" in err, err
    assert "writer process ended" in err, err
    assert not any(p.suffix in (".rrd", ".part") for p in out.iterdir())
    monkeypatch.undo()
    assert main(["run", str(scenario), "--out", str(out), "--quiet"]) == 0
    assert (out / "paper_fig10_push_tracking.rrd").exists()


def _pace(init):
    """``Recorder.__init__`` with a send every 1000 ticks (not once a second)."""

    def paced(self, *args, **kwargs):
        init(self, *args, **{**kwargs, "flush_every": 1000})

    return paced
