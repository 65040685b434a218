"""A PNG of a sweep's push map, made headlessly from its recording.

    python scripts/sweep_picture.py OUT/NAME-sweep.rrd [MORE.rrd ...] -o docs/sweep_map.png

It starts a headless Rerun viewer (the ``rerun`` executable rerun-sdk installs beside
this Python, else the one on ``PATH``), opens the
recordings (the blueprint each carries lays out the top view and the plots), and
saves a screenshot of the whole window. Several recordings open together, so two
settings can be shown in one picture.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import time
from pathlib import Path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", nargs="+")
    ap.add_argument("-o", "--output", required=True, help="PNG to write")
    ap.add_argument("--wait", type=float, default=5.0, help="seconds to let the viewer draw")
    args = ap.parse_args(argv)
    missing = [r for r in args.recordings if not Path(r).is_file()]
    if missing:
        print(f"sweep_picture: no such recording: {', '.join(missing)}", file=sys.stderr)
        return 2

    from rerun.experimental import ViewerClient

    # rerun-sdk's viewer executable lies beside the interpreter (a venv's bin/), which is
    # not on PATH when the venv's Python is run without activating it.
    here = str(Path(sys.executable).parent)
    os.environ["PATH"] = here + os.pathsep + os.environ.get("PATH", "")
    try:
        viewer = ViewerClient.spawn(headless=True, port=_free_port(), hide_welcome_screen=True)
        try:
            viewer.open(list(args.recordings))
            time.sleep(args.wait)
            viewer.set_time("direction_deg", sequence=360, play_state="paused")
            time.sleep(args.wait)
            viewer.save_screenshot(args.output)
        finally:
            try:
                viewer.quit()
            except ConnectionError:
                pass  # the viewer is gone already
    except RuntimeError as exc:  # no viewer executable
        first = str(exc).strip().splitlines()[0]
        print(f"sweep_picture: {first} (rerun-sdk installs it as `rerun`)", file=sys.stderr)
        return 1
    except (ConnectionError, OSError) as exc:
        print(
            f"sweep_picture: the headless Rerun viewer failed ({exc}). It renders with "
            "Vulkan; on a machine without a GPU, Mesa's software driver works "
            "(apt-get install mesa-vulkan-drivers).",
            file=sys.stderr,
        )
        return 1
    print(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
