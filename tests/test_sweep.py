"""``biped-dcm sweep``: cases, the bisection, engines, the resume file, the CLI."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from biped_dcm.scenario import load_scenario
from biped_dcm.sweep import Case, SweepSettings, bisect_case, make_cases, survives
from biped_dcm.sweep import bisection as bisection_module
from biped_dcm.sweep.store import CaseLog

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "scenarios" / "push_forward_tracking.toml"


def _lip(kind: str = "tracking"):
    return dataclasses.replace(load_scenario(ROBOT).with_controller(kind), backend="lip")


def _short_robot_scenario(tmp_path: Path) -> Path:
    """The forward-push scenario cut to three footprints (3.5 s simulated, not 5.5 s)."""
    text = ROBOT.read_text().replace(
        "footsteps = [[0.0, 0.0], [0.3, 0.3], [0.6, 0.0], [0.9, 0.3], [1.2, 0.0]]",
        "footsteps = [[0.0, 0.0], [0.3, 0.3], [0.6, 0.0]]",
    )
    assert "[0.6, 0.0]]" in text
    path = tmp_path / "short_push.toml"
    path.write_text(text.replace('name = "push_forward_tracking"', 'name = "short_push"'))
    return path


def test_cases_cover_the_directions_and_phases_of_the_steps_single_support():
    """Directions evenly spaced from +x, push starts at the phase of step 1's single
    support (1.2 s .. 2.0 s in the section-4 walk), phases outer."""
    sc = load_scenario(ROBOT)
    cases = make_cases(sc, SweepSettings(directions=4, phases=(0.25, 0.5)))
    assert [c.direction_deg for c in cases] == [0.0, 90.0, 180.0, 270.0] * 2
    assert [c.push_start for c in cases] == [1.4] * 4 + [1.6] * 4
    left = cases[1].push(3.0)
    assert left.force == (0.0, 30.0) and left.impulse == (0.0, pytest.approx(3.0))


def test_bad_settings_are_refused_naming_the_argument():
    """Every setting out of range raises a UsageError naming its option."""
    from biped_dcm.errors import UsageError

    for bad, option in [
        (dict(directions=0), "--directions"),
        (dict(phases=(1.0,)), "--phases"),
        (dict(phases=()), "--phases"),
        (dict(duration=0.0), "--duration"),
        (dict(resolution=-1.0), "--resolution"),
        (dict(max_impulse=0.1, resolution=0.5), "--max-impulse"),
    ]:
        with pytest.raises(UsageError, match=option):
            SweepSettings(**bad)
    with pytest.raises(UsageError, match="--step"):
        make_cases(load_scenario(ROBOT), SweepSettings(step=5))


@pytest.mark.parametrize("threshold", [0.0, 0.3, 4.5, 7.25, 9.99, 10.0, 25.0])
def test_bisection_finds_the_grid_margin_of_a_threshold(monkeypatch, threshold):
    """With survival ``impulse <= threshold`` the bisection returns the largest grid
    impulse at or below it and the next grid impulse (``None`` past the top), within
    ``runs_per_case`` runs, the same a linear scan of the grid finds."""

    def fake(scenario, case, impulse, early_stop=True):
        ok = impulse <= threshold
        return bisection_module.Outcome(impulse, ok, "x", "recovered" if ok else "f", None, None)

    monkeypatch.setattr(bisection_module, "survives", fake)
    settings = SweepSettings(max_impulse=10.0, resolution=0.25)
    row = bisect_case(None, settings, Case(0.0, 0.5, 1.6, 0.1))
    grid = [0.25 * i for i in range(1, 41)]
    scan = [j for j in grid if j <= threshold]
    assert row["impulse_max"] == (scan[-1] if scan else 0.0)
    beyond = [j for j in grid if j > threshold]
    assert row["impulse_fail"] == (beyond[0] if beyond else None)
    assert 1 <= row["runs"] <= settings.runs_per_case == 6


def test_bisection_on_the_point_mass_agrees_with_a_linear_scan():
    """On the point mass the bisected margin is where a scan of every grid impulse first
    fails, and the runs at both ends say so."""
    sc = _lip()
    settings = SweepSettings(max_impulse=16.0, resolution=2.0)
    case = Case(0.0, 0.4375, 1.55, 0.1)
    row = bisect_case(sc, settings, case)
    scan = [survives(sc, case, 2.0 * i).survived for i in range(1, 9)]
    first_fail = scan.index(False)
    assert all(scan[:first_fail])
    assert row["impulse_max"] == 2.0 * first_fail
    assert row["impulse_fail"] == 2.0 * (first_fail + 1)
    assert row["fail_reasons"] == ["dcm_diverged"]


def test_an_early_stopped_run_judges_its_push_as_the_whole_run_does():
    """On the point mass: a recovered run stops about one step time after the push with
    the same ``recovered_at`` as the run to its end; a failed one is failed both ways."""
    sc = _lip()
    case = Case(0.0, 0.4375, 1.55, 0.1)
    for impulse in (2.0, 6.0, 30.0):
        early, full = survives(sc, case, impulse), survives(sc, case, impulse, False)
        assert (early.survived, early.kind) == (full.survived, full.kind)
        assert early.recovered_at == full.recovered_at
        assert full.stopped_early is None
        if early.survived:
            assert full.sim_time == pytest.approx(6.001)
            assert early.stopped_early.startswith("settled")
            # the push ends at 1.65 s, then one step time (1 s) on the plan
            assert early.recovered_at + 1.0 - 1e-9 <= early.sim_time < 4.0
    assert not full.survived


def test_the_early_stop_leaves_the_robots_margins_as_they_are(tmp_path):
    """On the robot, bisecting with and without the early stop tries the same impulses
    with the same outcomes (so the same margins), the early runs simulating less. (On
    the full 8-direction x 3-phase maps of both controllers, 306 runs, all 48 margins
    were the same with 29-44 % less simulated time.)"""
    sc = load_scenario(_short_robot_scenario(tmp_path))
    settings = SweepSettings(max_impulse=16.0, resolution=2.0)
    for case in make_cases(sc, SweepSettings(directions=2, phases=(0.5,))):
        early = bisect_case(sc, settings, case)
        full = bisect_case(sc, dataclasses.replace(settings, early_stop=False), case)
        assert (early["impulse_max"], early["impulse_fail"]) == (
            full["impulse_max"],
            full["impulse_fail"],
        )
        # (a failed run stopped at its first broken foot condition names that, not the fall
        # that may have followed: the kinds may differ, the outcomes may not)
        outcomes = [[(t["impulse"], t["survived"]) for t in r["trials"]] for r in (early, full)]
        assert outcomes[0] == outcomes[1]
        assert sum(t["sim_time"] for t in early["trials"]) < sum(
            t["sim_time"] for t in full["trials"]
        )


def _rows(path: Path) -> list[dict]:
    return json.loads(path.read_text())["cases"]


def _sweep(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "biped_dcm.cli", "sweep", *args],
        capture_output=True,
        text=True,
        timeout=900,
    )


def test_engines_and_worker_counts_give_identical_rows(tmp_path):
    """A tiny robot sweep gives the same rows, bit for bit, on one process, on two
    worker processes and on a two-worker Dask LocalCluster."""
    pytest.importorskip("dask.distributed")
    scenario = _short_robot_scenario(tmp_path)
    common = ["--directions", "2", "--max-impulse", "12", "--resolution", "4", "--no-rrd"]
    outs = {}
    for name, extra in [
        ("one", ["--jobs", "1"]),
        ("two", ["--jobs", "2"]),
        ("dask", ["--jobs", "2", "--engine", "dask"]),
    ]:
        out = tmp_path / name
        proc = _sweep(str(scenario), *common, *extra, "--out", str(out), "--quiet")
        assert proc.returncode == 0, proc.stderr
        outs[name] = _rows(out / "short_push-sweep.json")
    assert outs["one"] == outs["two"] == outs["dask"]
    assert {r["direction_deg"] for r in outs["one"]} == {0.0, 180.0}
    assert all(r["runs"] == 2 for r in outs["one"])


def test_cli_writes_json_jsonl_and_map_and_resumes(tmp_path):
    """A point-mass sweep writes the results JSON, the JSONL of finished cases and the
    map recording; ``--resume`` after losing a case (and a half-written line) reruns only
    that case and gives the same rows."""
    sc = tmp_path / "lip_push.toml"
    sc.write_text(
        ROBOT.read_text()
        .replace('backend = "mujoco"', 'backend = "lip"')
        .replace('name = "push_forward_tracking"', 'name = "lip_push"')
    )
    args = [str(sc), "--directions", "3", "--max-impulse", "16", "--resolution", "4", "--jobs", "1"]
    proc = _sweep(*args, "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert "survived" in proc.stdout and "runs" in proc.stderr
    rows = _rows(tmp_path / "lip_push-sweep.json")
    assert len(rows) == 3
    for key in ("direction_deg", "phase", "push_start", "duration", "impulse_max",
                "impulse_fail", "runs", "fail_reasons"):  # fmt: skip
        assert key in rows[0]
    assert (tmp_path / "lip_push-sweep.rrd").stat().st_size > 1000
    jsonl = tmp_path / "lip_push-sweep.jsonl"
    lines = jsonl.read_text().splitlines()
    assert len(lines) == 4 and "sweep" in json.loads(lines[0])
    jsonl.write_text("\n".join(lines[:3]) + "\n" + lines[3][:20])  # one case lost mid-write
    proc = _sweep(*args, "--out", str(tmp_path), "--resume")
    assert proc.returncode == 0, proc.stderr
    assert "resuming: 2 of 3 cases done" in proc.stderr
    assert _rows(tmp_path / "lip_push-sweep.json") == rows
    assert len(jsonl.read_text().splitlines()) == 4


def test_resume_refuses_a_file_of_other_settings(tmp_path):
    """``--resume`` on a JSONL written with other settings is an error, not a mix."""
    header = {"scenario": {}, "settings": {"directions": 3}}
    log = CaseLog(tmp_path / "x.jsonl", header)
    log.start([])
    from biped_dcm.errors import UsageError

    with pytest.raises(UsageError, match="other settings"):
        CaseLog(tmp_path / "x.jsonl", {**header, "settings": {"directions": 4}}).load()
    assert CaseLog(tmp_path / "x.jsonl", header).load() == []


@pytest.mark.parametrize(
    "args, words",
    [
        (["--phases", "0.5,abc"], "--phases"),
        (["--phases", "1.5"], "--phases"),
        (["--resolution", "0"], "--resolution"),
        (["--directions", "0"], "--directions"),
        (["--engine", "spark"], "--engine"),
        (["--jobs", "-1"], "--jobs"),
        (["--step", "9"], "--step"),
    ],
)
def test_bad_sweep_arguments_exit_2_with_one_line(tmp_path, args, words):
    """Bad sweep arguments: exit code 2 and one line naming the option, no traceback."""
    proc = _sweep(str(ROBOT), *args, "--out", str(tmp_path))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in proc.stderr


def test_bench_sweep_script_prints_runs_per_minute_and_the_ratio():
    """``scripts/bench_sweep.py`` with its smallest arguments (the point mass, one run
    per setting) prints both rates and their ratio."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_sweep.py"), "--runs", "1", "--jobs", "1",
         "--backend", "lip"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "runs/min" in proc.stdout and "ratio" in proc.stdout


def test_an_interrupted_sweep_keeps_its_finished_cases(tmp_path):
    """SIGINT in the middle of a two-worker sweep: exit 130, every finished case is in
    the JSONL intact, and ``--resume`` completes it with the rows of an uninterrupted
    sweep."""
    import signal
    import time

    sc = tmp_path / "lip_push.toml"
    sc.write_text(
        ROBOT.read_text()
        .replace('backend = "mujoco"', 'backend = "lip"')
        .replace('name = "push_forward_tracking"', 'name = "lip_push"')
    )
    args = [str(sc), "--directions", "6", "--max-impulse", "16", "--resolution", "1", "--jobs"]
    cmd = [sys.executable, "-m", "biped_dcm.cli", "sweep", *args, "2", "--quiet", "--no-rrd"]
    jsonl = tmp_path / "a" / "lip_push-sweep.jsonl"
    proc = subprocess.Popen([*cmd, "--out", str(tmp_path / "a")], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if jsonl.exists() and len(jsonl.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep finished before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    kept = [json.loads(line)["case"] for line in jsonl.read_text().splitlines()[1:]]
    assert 1 <= len(kept) < 6 and "--resume continues" in err
    resumed = subprocess.run([*cmd, "--out", str(tmp_path / "a"), "--resume"], capture_output=True)
    assert resumed.returncode == 0, resumed.stderr
    fresh = subprocess.run([*cmd, "--out", str(tmp_path / "b")], capture_output=True)
    assert fresh.returncode == 0, fresh.stderr
    rows = _rows(tmp_path / "a" / "lip_push-sweep.json")
    assert rows == _rows(tmp_path / "b" / "lip_push-sweep.json")
    assert all(k in rows for k in kept)


def test_the_map_keeps_its_labels_clear_of_the_stance_foot_and_the_polygons(tmp_path):
    """Read back from the map recording: the direction labels lie beyond the largest
    impulse of the map (clear of every polygon, the rings and the stance foot) and name
    their axes; the ring labels say N s."""
    from rerun.chunk import RrdReader

    from biped_dcm.recording.sweep_map import METERS_PER_NS, write_sweep_map

    rows = [
        {"direction_deg": d, "phase": 0.5, "push_start": 1.6, "impulse_max": m,
         "impulse_fail": m + 0.5}
        for d, m in [(0.0, 24.0), (90.0, 20.0), (180.0, 6.0), (270.0, 11.0)]
    ]  # fmt: skip
    result = {"name": "x", "controller": "tracking", "backend": "mujoco", "cases": rows,
              "settings": {"stance_foot": [0.3, 0.3], "max_impulse": 24.0, "duration": 0.1,
                           "step": 1, "resolution": 0.5}}  # fmt: skip
    path = write_sweep_map(tmp_path / "map.rrd", load_scenario(ROBOT), result)
    store = RrdReader(path).stream().collect()
    found = {}
    for chunk in store.stream().to_chunks():
        if chunk.entity_path == "/world/map/axis_labels":
            batch = chunk.to_record_batch()
            for name in ("Points3D:positions", "Points3D:labels"):
                if name in batch.schema.names:
                    found[name] = batch.column(name).to_pylist()[0]
    assert found["Points3D:labels"] == ["0 deg: +x, forward", "90 deg: +y, left"]
    positions = found["Points3D:positions"]
    for (x, y, _), direction in zip(positions, ((1, 0), (0, 1)), strict=True):
        offset = (x - 0.3, y - 0.3)
        assert math.hypot(*offset) > METERS_PER_NS * 24.5  # beyond the 24.5 N s that failed
        assert offset[0] * direction[0] + offset[1] * direction[1] > METERS_PER_NS * 24.5


@pytest.mark.skipif(
    not __import__("os").environ.get("BIPED_DCM_VIEWER_TESTS"),
    reason="needs a headless Rerun viewer (set BIPED_DCM_VIEWER_TESTS=1)",
)
def test_sweep_picture_script_saves_a_png_of_a_map(tmp_path):
    """``scripts/sweep_picture.py`` turns a sweep's recording into a PNG, headlessly."""
    import os

    from biped_dcm.recording.sweep_map import write_sweep_map

    sc = load_scenario(ROBOT)
    rows = [
        {
            "direction_deg": d,
            "phase": 0.5,
            "push_start": 1.6,
            "impulse_max": m,
            "impulse_fail": m + 1,
        }
        for d, m in [(0.0, 8.0), (120.0, 5.0), (240.0, 6.0)]
    ]
    result = {"name": "x", "controller": "tracking", "backend": "mujoco", "cases": rows,
              "settings": {"stance_foot": [0.3, 0.3], "max_impulse": 10.0, "duration": 0.1,
                           "step": 1, "resolution": 1.0}}  # fmt: skip
    rrd = write_sweep_map(tmp_path / "map.rrd", sc, result)
    png = tmp_path / "map.png"
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "sweep_picture.py"), str(rrd), "-o", str(png),
         "--wait", "3"],
        capture_output=True, text=True, timeout=180, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert png.stat().st_size > 10_000
