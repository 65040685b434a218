"""Mutation fuzzer for scenario files: no traceback, no hang, strict JSON, whatever the file.

Each case takes one of the scenarios in ``scenarios/`` (point mass or robot), applies one
to three seeded mutations (delete or duplicate a key, swap a value's type, extreme numbers
such as 1e308, 1e-300, -0.0, NaN, huge integers, long / NUL / path-like names, empty
arrays, deep nesting, huge counts, byte-level damage), writes it, and runs
``biped-dcm run FILE --out DIR --quiet`` in this process. A case fails if

- anything escapes ``biped_dcm.cli.main`` (a traceback for the user),
- it runs past ``--timeout`` seconds (a hang),
- exit 2 (bad input) does not print exactly one line ``FILE: KEY: problem``,
- exit 0 or 1 leaves no results JSON, or one that is not strict JSON (``Infinity``,
  ``NaN``), or writes a file outside ``--out``,
- any other exit code but 3 (a failure after validation, one line) comes back.

Usage::

    python scripts/fuzz_scenarios.py --seed 7 --lip 900 --robot 100 [--keep DIR]

Prints one line per failing case and a summary; exits 1 if any case failed.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import random
import re
import signal
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

EXTREME_NUMBERS = [
    1e308,
    -1e308,
    1e-300,
    -1e-300,
    -0.0,
    0.0,
    0,
    -1,
    10**400,
    -(10**400),
    2**63,
    2**64 + 1,
    1e-17,
    1e-9,
    1e12,
    math.inf,
    -math.inf,
    math.nan,
    5e-324,
    1.7976931348623157e308,
    1e-200,
    1e-160,
    100.0,
    1000,
]
STRINGS = [
    "",
    "x" * 300,
    "a\x00b",
    "../../x",
    "/abs/p",
    "a/b",
    ".",
    "..",
    "nan",
    "inf",
    "1e308",
    "con",
    "ü" * 10,
    " ",
    "a\nb",
    "-rf",
]


def scenario_files(backend: str) -> list[Path]:
    """The repository's scenarios of one backend (``"lip"`` or ``"mujoco"``)."""
    out = []
    for p in sorted(SCENARIOS.glob("*.toml")):
        doc = tomllib.loads(p.read_text())
        if doc.get("backend", "lip") == backend:
            out.append(p)
    return out


# ----------------------------------------------------------------------------- TOML out


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _toml_value(v, depth: int = 0) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # JSON escapes are valid TOML basic-string escapes
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x, depth + 1) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """A TOML text for ``doc`` (tables, arrays of tables, inline values)."""
    lines = []
    tables = []
    for k, v in doc.items():
        if isinstance(v, dict) and v:
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            tables.append((k, v))
        else:
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in tables:
        if isinstance(v, dict):
            lines.append(f"\n[{_toml_key(k)}]")
            lines.extend(f"{_toml_key(kk)} = {_toml_value(vv)}" for kk, vv in v.items())
        else:
            for item in v:
                lines.append(f"\n[[{_toml_key(k)}]]")
                lines.extend(f"{_toml_key(kk)} = {_toml_value(vv)}" for kk, vv in item.items())
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- mutations

#: Keys a scenario may have, per table, to add when missing (so mutations reach them).
KNOWN = {
    "": ["name", "description", "backend"],
    "model": ["omega", "com_height", "mass", "sole_length", "sole_width"],
    "plan": ["footsteps", "step_time", "double_support", "dcm_end", "initial_com"],
    "controller": ["kind", "b", "min_horizon", "clamp_zmp", "zmp_margin"],
    "sim": ["dt", "settle", "fall_dcm_error"],
    "robot": [
        "stance_width",
        "swing_clearance",
        "weight_shift",
        "kp",
        "kd",
        "multibody_offset",
        "joint_level",
        "cmp_strategy",
    ],
    "expect": ["outcome", "dcm_error_max", "dcm_error_final", "recovery_time_max"],
    "push": ["start", "duration", "force", "body", "point"],
    "sensing": [
        "estimator", "seed", "latency", "noise_scale", "gyro_noise", "gyro_bias", "accel_noise",
        "orientation_noise", "encoder_resolution", "encoder_noise", "joint_velocity_noise",
        "force_noise", "torque_noise",
    ],
    "recovery": ["dcm_error", "sole_slip", "sole_tilt", "swing_impulse", "sole_overlap"],
    "stepping": [
        "enabled",
        "step_length_forward",
        "step_length_backward",
        "width_min",
        "width_max",
        "swing_time_min",
        "swing_speed_max",
        "freeze",
        "period",
        "ankle_share",
        "weight_step",
        "weight_time",
        "weight_offset",
        "horizon",
        "weight_step_next",
        "weight_offset_next",
        "double_support_min",
    ],
}  # fmt: skip


#: Values at the documented bounds (scenarios/README.md), to check the bounds are safe:
#: (table, key) -> values just inside or on the bound.
EDGES = {
    ("model", "omega"): [0.3133, 31.32, 3.979, 4.52],
    ("model", "com_height"): [0.01, 100.0, 0.48, 0.62],
    ("model", "mass"): [0.01, 1e5],
    ("model", "sole_length"): [0.01, 2.0],
    ("model", "sole_width"): [0.01, 2.0],
    ("plan", "step_time"): [0.01, 10.0, 0.2, 0.4],
    ("plan", "double_support"): [0.0, 0.199, 0.79],
    ("plan", "dcm_end"): [[1000.0, -1000.0], [0.0, 0.0]],
    ("plan", "initial_com"): [[-1000.0, 1000.0], [0.1, 0.1]],
    ("controller", "b"): [1.001, 100.0],
    ("controller", "min_horizon"): [0.001, 10.0],
    ("controller", "zmp_margin"): [0.0, 0.0049, 0.0599],
    ("controller", "clamp_zmp"): [True, False],
    ("sim", "dt"): [1e-4, 0.01],
    ("sim", "settle"): [0.0, 60.0],
    ("sim", "fall_dcm_error"): [1e-300, 100.0],
    ("robot", "stance_width"): [0.15, 0.4],
    ("robot", "swing_clearance"): [0.0, 0.3],
    ("robot", "weight_shift"): [0.2, 10.0],
    ("robot", "kp"): [1e-300, 1e5],
    ("robot", "kd"): [0.0, 1e4],
    ("robot", "joint_level"): ["torque", "position"],
    ("push", "start"): [0.0, 1e-9],
    ("push", "duration"): [1e-300, 1e-9, 1000.0],
    ("push", "force"): [[1e4, -1e4], [-1e4, 0.0], [0.0, 0.0]],
    ("push", "point"): [[10.0, -10.0, 10.0]],
    ("sensing", "estimator"): ["ground_truth", "kinematic_inertial"],
    ("sensing", "seed"): [0, 2**63 - 1],
    ("sensing", "latency"): [0.0, 0.1, 0.005],
    ("sensing", "noise_scale"): [0.0, 100.0, 3.0],
    ("sensing", "gyro_noise"): [0.0, 10.0],
    ("sensing", "gyro_bias"): [0.0, 10.0],
    ("sensing", "accel_noise"): [0.0, 100.0],
    ("sensing", "encoder_resolution"): [0.0, 1.0],
    ("sensing", "encoder_noise"): [0.0, 1.0],
    ("sensing", "joint_velocity_noise"): [100.0],
    ("sensing", "force_noise"): [0.0, 1000.0],
    ("sensing", "torque_noise"): [100.0],
    ("recovery", "dcm_error"): [1e-300, 1e300],
    ("recovery", "sole_slip"): [1e-300, 1e300],
    ("recovery", "sole_tilt"): [1e-300, 1e300],
    ("recovery", "swing_impulse"): [1e-300, 1e300],
    ("recovery", "sole_overlap"): [0.0, 1e300],
    ("stepping", "enabled"): [True, False],
    ("stepping", "step_length_forward"): [1e-300, 0.6],
    ("stepping", "step_length_backward"): [0.0, 0.6],
    ("stepping", "width_min"): [1e-300, 0.38],
    ("stepping", "width_max"): [0.15, 0.6],
    ("stepping", "swing_time_min"): [1e-300, 10.0],
    ("stepping", "swing_speed_max"): [0.01, 100.0],
    ("stepping", "freeze"): [0.0, 10.0],
    ("stepping", "period"): [0.001, 1.0],
    ("stepping", "ankle_share"): [0.0, 1.0],
    ("stepping", "weight_step"): [1e-6, 1e6],
    ("stepping", "weight_time"): [1e-6, 1e6],
    ("stepping", "weight_offset"): [1e-6, 1e6],
    ("stepping", "horizon"): [1, 2],
    ("stepping", "weight_step_next"): [1e-6, 1e6],
    ("stepping", "weight_offset_next"): [1e-6, 1e6],
    ("stepping", "double_support_min"): [0.0, 10.0],
}


def _paths(doc, prefix=()):
    """Every (container, key, dotted path) in a parsed document."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append((doc, k, (*prefix, k)))
            out.extend(_paths(v, (*prefix, k)))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append((doc, i, (*prefix, i)))
            out.extend(_paths(v, (*prefix, i)))
    return out


def _random_value(rng: random.Random, old):
    choice = rng.random()
    if choice < 0.45:
        return rng.choice(EXTREME_NUMBERS)
    if choice < 0.6:
        return rng.choice(STRINGS)
    if choice < 0.7:
        return rng.choice([True, False, [], {}, [[]], [1.0], {"a": 1}])
    if isinstance(old, int | float) and not isinstance(old, bool) and math.isfinite(old):
        return old * rng.choice([-1, 1e3, 1e-3, 1e6, 1e-6, 0.5, 2, 10, 0.1])
    return rng.choice([0.5, 1, -2.0, 3.0])


def _nested(depth: int, kind: str) -> str:
    """TOML text of ``depth`` nested arrays or inline tables around 1.0."""
    if kind == "array":
        return "[" * depth + "1.0" + "]" * depth
    return "{a = " * depth + "1.0" + "}" * depth


_NEST = "__nested_value__"


def _table(doc: dict, name: str) -> dict:
    """``doc[name]`` as a table (an earlier mutation may have made it another type)."""
    if not isinstance(doc.get(name), dict):
        doc[name] = {}
    return doc[name]


@dataclass
class Mutant:
    """A mutated scenario: its text and the key paths the mutations touched."""

    text: str
    keys: list[str] = field(default_factory=list)
    ops: list[str] = field(default_factory=list)
    path: Path | None = None


def _dotted(path) -> str:
    s = ""
    for p in path:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else str(p))
    return s


def mutate(text: str, rng: random.Random) -> Mutant:
    """One to three random mutations of a scenario's text."""
    doc = tomllib.loads(text)
    mut = Mutant("")
    text_ops = []
    nest_text = "1.0"
    for _ in range(rng.choice([1, 1, 1, 2, 3])):
        op = rng.choice(
            [
                "delete",
                "replace",
                "replace",
                "replace",
                "add",
                "add",
                "scale",
                "empty",
                "nest",
                "many",
                "name",
                "text",
                "edge",
                "edge",
            ]
        )
        paths = _paths(doc)
        if op == "delete" and paths:
            cont, k, path = rng.choice(paths)
            del cont[k]
            mut.keys.append(_dotted(path))
        elif op in ("replace", "scale") and paths:
            leaves = [x for x in paths if not isinstance(x[0][x[1]], dict | list)] or paths
            cont, k, path = rng.choice(leaves)
            old = cont[k]
            if op == "scale" and isinstance(old, int | float) and not isinstance(old, bool):
                cont[k] = old * rng.choice([-1, 1e3, 1e-3, 1e6, 1e-6, 1e300, 1e-300])
            else:
                cont[k] = _random_value(rng, old)
            mut.keys.append(_dotted(path))
        elif op == "add":
            table = rng.choice(list(KNOWN))
            key = rng.choice(KNOWN[table])
            value = _random_value(rng, 1.0)
            if table == "":
                doc[key] = value
            elif table == "push":
                pushes = doc.setdefault("push", [])
                if not isinstance(pushes, list):
                    continue
                if not pushes or rng.random() < 0.3:
                    pushes.append({"start": 0.5, "duration": 0.1, "force": [10.0, 0.0]})
                if isinstance(pushes[-1], dict):
                    pushes[-1][key] = value
                table = f"push[{len(pushes) - 1}]"
            else:
                t = doc.setdefault(table, {})
                if not isinstance(t, dict):
                    continue
                t[key] = value
            mut.keys.append(f"{table}.{key}" if table else key)
        elif op == "empty":
            table = rng.choice(["plan", "push", "controller"])
            if table == "plan":
                _table(doc, "plan")["footsteps"] = rng.choice([[], [[]], [[0.0, 0.0]]])
                mut.keys.append("plan.footsteps")
            elif table == "push":
                doc["push"] = rng.choice([[], [{}]])
                mut.keys.append("push")
            else:
                doc["controller"] = {}
                mut.keys.append("controller")
        elif op == "nest":
            leaves = paths or [(doc, "name", ("name",))]
            cont, k, path = rng.choice(leaves)
            cont[k] = _NEST
            nest_text = _nested(rng.choice([10, 200, 1000]), rng.choice(["array", "table"]))
            mut.keys.append(_dotted(path))
        elif op == "many":
            what = rng.choice(["footsteps", "push"])
            count = rng.choice([100, 1000, 20000])
            if what == "footsteps":
                _table(doc, "plan")["footsteps"] = [[0.1 * i, 0.3 * (i % 2)] for i in range(count)]
                mut.keys.append("plan.footsteps")
            else:
                doc["push"] = [
                    {"start": 0.01 * i, "duration": 0.01, "force": [1.0, 0.0]} for i in range(count)
                ]
                mut.keys.append("push")
        elif op == "name":
            doc[rng.choice(["name", "description"])] = rng.choice(STRINGS)
            mut.keys.append("name")
        elif op == "edge":
            (table, key), values = rng.choice(list(EDGES.items()))
            value = rng.choice(values)
            if table == "push":
                pushes = doc.get("push")
                if not isinstance(pushes, list) or not pushes or not isinstance(pushes[0], dict):
                    doc["push"] = pushes = [{"start": 0.5, "duration": 0.1, "force": [10.0, 0.0]}]
                pushes[0][key] = value
                mut.keys.append(f"push[0].{key}")
            else:
                t = doc.setdefault(table, {})
                if not isinstance(t, dict):
                    continue
                if key in ("omega", "com_height"):
                    t.pop("omega", None)
                    t.pop("com_height", None)
                t[key] = value
                mut.keys.append(f"{table}.{key}")
        elif op == "text":
            text_ops.append(rng.choice(["dup", "cut", "bytes", "deep"]))
        mut.ops.append(op)
    out = to_toml(doc).replace(json.dumps(_NEST), nest_text)
    for op in text_ops:
        lines = out.splitlines()
        if op == "dup" and lines:
            i = rng.randrange(len(lines))
            lines.insert(i, lines[i])
            out = "\n".join(lines)
        elif op == "cut":
            out = out[: rng.randrange(len(out) + 1)]
        elif op == "bytes" and out:
            b = bytearray(out.encode())
            for _ in range(rng.randint(1, 5)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            out = b.decode("utf-8", errors="surrogateescape")
        elif op == "deep":
            depth = rng.choice([500, 1000, 5000])
            out += "\nz = " + "[" * depth + "]" * depth + "\n"
        mut.ops.append(op)
    mut.text = out
    return mut


# ----------------------------------------------------------------------------- running


class Hang(BaseException):
    """A case ran past its time limit."""


@dataclass
class Outcome:
    """What one case did."""

    code: int | None
    problem: str | None
    seconds: float
    err: str


def _strict_json(text: str) -> None:
    def bad(name):
        raise ValueError(f"non-strict JSON constant {name}")

    json.loads(text, parse_constant=bad)


def run_case(path: Path, out: Path, timeout: float) -> Outcome:
    """Run ``biped-dcm run`` on one file in this process and judge what it did."""
    from biped_dcm.cli import main

    stdout, stderr = io.StringIO(), io.StringIO()

    def on_alarm(signum, frame):
        raise Hang

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    t0 = time.perf_counter()
    code, problem = None, None
    try:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = main(["run", str(path), "--out", str(out), "--quiet"])
    except Hang:
        problem = f"hang (> {timeout:g} s)"
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 2
    except BaseException as exc:  # noqa: BLE001 - the fuzzer's whole point
        import traceback

        problem = "traceback: " + "".join(traceback.format_exception(exc))[-1500:]
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    seconds = time.perf_counter() - t0
    err = stderr.getvalue()
    if problem is None:
        problem = judge(path, out, code, err)
    return Outcome(code, problem, seconds, err.strip())


def judge(path: Path, out: Path, code: int | None, err: str) -> str | None:
    """Why a finished case is wrong, or ``None``."""
    if "Traceback" in err:
        return "traceback in stderr: " + err[-800:]
    lines = err.strip().splitlines()
    if code == 2:
        if len(lines) != 1:
            return f"exit 2 with {len(lines)} lines: {err[:400]!r}"
        prefix = f"biped-dcm: error: {path}: "
        if not lines[0].startswith(prefix) or key_named(lines[0][len(prefix) :]) is None:
            return f"exit 2 without FILE: KEY: problem: {lines[0][:300]!r}"
        return None
    if code == 3:
        if "internal error" in err:
            return "traceback (caught as an internal error): " + err[:600]
        if len(lines) != 1:
            return f"exit 3 with {len(lines)} lines: {err[:400]!r}"
        return None
    if code not in (0, 1):
        return f"unexpected exit code {code}: {err[:300]!r}"
    jsons = list(out.rglob("*.json"))
    if len(jsons) != 1:
        return f"exit {code} but {len(jsons)} results JSON files in --out"
    try:
        _strict_json(jsons[0].read_text())
    except ValueError as exc:
        return f"results JSON not strict: {exc}"
    return None


#: What names the place of a problem in a bad-input message: a key path
#: (``plan.footsteps[1][0]``), or where in the file a TOML syntax error is, or the file.
_KEY = re.compile(
    r"([A-Za-z_][\w\-]*(\[\d+\])*(\.[\w\-]+(\[\d+\])*)*|'.*?'|\(file\)|\(toml\)"
    r"|line \d+, column \d+|end of document): \S"
)


def key_of_error(err: str, path: Path) -> str | None:
    """The key a one-line bad-input message on stderr names for ``path``."""
    prefix = f"biped-dcm: error: {path}: "
    return key_named(err[len(prefix) :]) if err.startswith(prefix) else None


def key_named(message: str) -> str | None:
    """The key (or place) a one-line bad-input message names after ``FILE: ``."""
    m = _KEY.match(message)
    return m.group(1) if m else None


def outside(root: Path, before: set[Path]) -> list[Path]:
    """Files that appeared outside ``root``'s ``out`` folder since ``before`` was taken."""
    now = {p for p in root.rglob("*") if p.is_file()}
    return sorted(p for p in now - before if "out" not in p.relative_to(root).parts[:1])


def campaign(
    seed: int,
    n_lip: int,
    n_robot: int,
    timeout: float = 120.0,
    keep: Path | None = None,
    report=print,
) -> dict:
    """Run ``n_lip`` point-mass and ``n_robot`` robot mutants; returns the counts."""
    rng = random.Random(seed)
    sources = {"lip": scenario_files("lip"), "mujoco": scenario_files("mujoco")}
    cases = [("lip", i) for i in range(n_lip)] + [("mujoco", i) for i in range(n_robot)]
    counts = {"files": 0, "tracebacks": 0, "hangs": 0, "non_strict_json": 0, "other": 0}
    codes: dict[int | None, int] = {}
    failures = []
    records: list[tuple[Mutant, Outcome]] = []
    for backend, i in cases:
        src = rng.choice(sources[backend])
        mut = mutate(src.read_text(), rng)
        with tempfile.TemporaryDirectory(prefix="fuzz-") as tmp:
            root = Path(tmp)
            case_dir = root / "case" / "deeper"
            case_dir.mkdir(parents=True)
            path = case_dir / f"{backend}_{i:04d}.toml"
            mut.path = path
            path.write_bytes(mut.text.encode("utf-8", errors="surrogateescape"))
            out = root / "out"
            before = {p for p in root.rglob("*") if p.is_file()}
            res = run_case(path, out, timeout)
            stray = outside(root, before | {path})
            if res.problem is None and stray:
                res.problem = "wrote outside --out: " + ", ".join(map(str, stray))
            counts["files"] += 1
            codes[res.code] = codes.get(res.code, 0) + 1
            records.append((mut, res))
            if res.problem:
                kind = (
                    "tracebacks"
                    if "traceback" in res.problem
                    else "hangs"
                    if res.problem.startswith("hang")
                    else "non_strict_json"
                    if "not strict" in res.problem
                    else "other"
                )
                counts[kind] += 1
                failures.append((src.name, mut, res))
                report(f"FAIL {backend} #{i} from {src.name} ops={mut.ops} keys={mut.keys}")
                report("     " + res.problem.replace("\n", "\n     ")[-1200:])
                if keep is not None:
                    keep.mkdir(parents=True, exist_ok=True)
                    (keep / path.name).write_bytes(path.read_bytes())
    counts["exit_codes"] = {str(k): v for k, v in sorted(codes.items(), key=lambda x: str(x))}
    counts["failures"] = failures
    counts["records"] = records
    return counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lip", type=int, default=900, help="point-mass mutants")
    ap.add_argument("--robot", type=int, default=100, help="robot (mujoco) mutants")
    ap.add_argument("--timeout", type=float, default=120.0, help="hang limit per case [s]")
    ap.add_argument("--keep", type=Path, help="copy failing files here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    counts = campaign(args.seed, args.lip, args.robot, args.timeout, args.keep)
    counts.pop("failures")
    counts.pop("records")
    print(
        f"seed {args.seed}: {counts['files']} files in {time.perf_counter() - t0:.0f} s; "
        f"{counts['tracebacks']} tracebacks, {counts['hangs']} hangs, "
        f"{counts['non_strict_json']} non-strict JSON, {counts['other']} other; "
        f"exit codes {counts['exit_codes']}"
    )
    bad = counts["tracebacks"] + counts["hangs"] + counts["non_strict_json"] + counts["other"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
