"""The README's results table, from the results JSONs of a `biped-dcm check` run.

    biped-dcm check scenarios/ --out out/check
    python scripts/results_table.py out/check

Prints one Markdown row per robot scenario: outcome, the DCM error against the plan, the
state estimate's DCM error against the truth, the ZMP-CoP error, the largest touch-down
error, and the physical foot metrics a recovery is judged on (largest stance slip,
loaded-sole tilt, swing-foot ground impulse, largest |torque| / limit). Every figure is
read from the JSON; nothing is computed here but units.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

COLUMNS = (
    ("DCM err RMS", "dcm_error_rms", 1e3, "mm"),
    ("estimate err RMS", "estimate_dcm_error_rms", 1e3, "mm"),
    ("ZMP-CoP RMS", "zmp_cop_rms", 1e3, "mm"),
    ("touch-down max", "touchdown_error_max", 1e3, "mm"),
    ("stance slip max", "stance_slip_max", 1e3, "mm"),
    ("sole tilt max", "foot_tilt_max", 1.0, "rad"),
    ("swing impulse", "swing_contact_impulse", 1.0, "N s"),
    ("torque / limit", "torque_limit_ratio_max", 1.0, ""),
)


def _cell(value, scale: float, unit: str) -> str:
    if value is None:
        return ""
    v = value * scale
    text = f"{v:.1f}" if unit == "mm" else f"{v:.3f}" if unit == "rad" else f"{v:.2f}"
    return f"{text} {unit}".strip()


def outcome(result: dict) -> str:
    if result.get("fell"):
        return f"falls at {result['fall_time']:.2f} s ({result.get('fall_cause') or 'fall'})"
    pushes = result.get("pushes") or []
    if pushes:
        ok = all(p.get("recovered_at") is not None for p in pushes)
        return "recovers" if ok else "no fall, not recovered"
    return "walks"


def table(folder: Path) -> str:
    rows = []
    for path in sorted(folder.glob("*.json")):
        try:
            result = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise SystemExit(f"{path}: cannot read results JSON: {exc}") from None
        if not isinstance(result, dict) or result.get("backend") != "mujoco":
            continue
        metrics = result.get("metrics") or {}
        kind = (result.get("controller") or {}).get("kind", "")
        fell = bool(result.get("fell"))
        cells = [
            "" if fell else _cell(metrics.get(key), scale, unit) for _, key, scale, unit in COLUMNS
        ]
        rows.append(f"| {result['scenario']} | {kind} | {outcome(result)} | " + " | ".join(cells))
    if not rows:
        raise SystemExit(f"{folder}: no robot results JSON here (run `biped-dcm check --out`)")
    head = "| scenario | controller | outcome | " + " | ".join(c[0] for c in COLUMNS) + " |"
    rule = "|" + "---|" * (3 + len(COLUMNS))
    return "\n".join([head, rule, *(r + " |" for r in rows)])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="the --out folder of a biped-dcm check run")
    args = ap.parse_args(argv)
    if not args.folder.is_dir():
        print(f"{args.folder}: not a folder", file=sys.stderr)
        return 2
    print(table(args.folder))
    return 0


if __name__ == "__main__":
    sys.exit(main())
