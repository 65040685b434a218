"""What the command line returns, writes and prints besides the runs: its exit codes,
the results JSON (atomically), checks that an output path can be written before
anything runs, and one-line texts."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from biped_dcm.errors import RunError, UsageError

#: Exit codes (a contract with users' CI; the command line's docstring says when).
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_RUN_ERROR, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def one_line(text: str, limit: int = 300) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def mm(x) -> str:
    return "n/a" if x is None else f"{1000 * x:.2f} mm"


def write_json(result: dict[str, Any], dest: str | None) -> None:
    """Write the results JSON (strict, atomically: never half a file); ``-``: stdout."""
    from biped_dcm.results import results_json, write_text_atomic

    text = results_json(result)
    if dest == "-":
        print(text)
    elif dest:
        try:
            write_text_atomic(dest, text + "\n")
        except OSError as exc:
            raise RunError(f"cannot write the results {dest}: {exc.strerror or exc}") from None


def check_output_path(dest: str, what: str, need_bytes: int = 0) -> None:
    """Make sure ``dest`` can be written before anything is simulated.

    Creates its folder if needed and writes (then removes) a probe file there.

    Raises:
        UsageError: ``dest`` is a folder, its folder is a file or cannot be made or
            written, or the disk there has less than ``need_bytes`` free.
    """
    p = Path(dest)
    if p.is_dir():
        raise UsageError(f"{what} {dest}: is a folder, not a file")
    parent = p.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise UsageError(
            f"{what} {dest}: {_existing_file(parent)} is a file, not a folder"
        ) from None
    except OSError as exc:
        raise UsageError(f"{what} {dest}: cannot create {parent}: {exc.strerror or exc}") from None
    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".biped-dcm-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UsageError(
            f"{what} {dest}: cannot write in {parent}: {exc.strerror or exc}"
        ) from None
    free = shutil.disk_usage(parent).free
    if free < need_bytes:
        raise UsageError(
            f"{what} {dest}: {free / 1e6:.1f} MB free in {parent}, "
            f"the run needs about {need_bytes / 1e6:.1f} MB"
        )


def _existing_file(folder: Path) -> Path:
    """The ancestor of ``folder`` that exists as a file (why it cannot be made)."""
    for p in (folder, *folder.parents):
        if p.exists():
            return p
    return folder


#: Disk space a run needs: the results JSON and, per tick, the recording [bytes].
JSON_BYTES = 2_000_000
RRD_BYTES_PER_TICK = {"lip": 400, "mujoco": 1500}


def add_set_argument(parser, help: str | None = None) -> None:
    """``--set TABLE.KEY=VALUE``, repeatable: scenario keys set over the file."""
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="TABLE.KEY=VALUE",
        help=help
        or "set a scenario key over the file, VALUE in TOML (e.g. --set "
        "stepping.enabled=true); repeat for more keys",
    )
