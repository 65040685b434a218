"""Rerun in a process of its own: :class:`WriterProcess`, a stand-in for an
:class:`~biped_dcm.recording.writer.RrdWriter` that makes the same calls in a child
Python.

Why: importing rerun takes ~0.35-0.5 s and turning a second of rows into Rerun columns a
few milliseconds; in a child started before the run's own imports, both happen on the
other core while the robot is set up and run. ``biped-dcm run`` uses one; the library's
default stays in process.

How: each call is pickled and put on a queue; a thread of this process writes the queue
to the child's stdin (so a call never waits for the child, which is still importing
rerun when the first ones come), and the child makes the call on its ``RrdWriter``. Only
:meth:`WriterProcess.flush` with ``wait`` and :meth:`WriterProcess.disconnect` wait for
the child's answer; an error in an earlier call (Rerun cannot write the file) is raised
by the next call that waits, as the ``RuntimeError`` an in-process writer would have
raised. The child ignores the stop signals (Ctrl-C reaches the whole process group): it
goes on until this process has closed the recording, and if this process dies it sees
the end of its input, finishes the file it was writing and exits.
"""

from __future__ import annotations

import atexit
import collections
import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import threading

__all__ = ["WriterProcess", "prestart", "take"]

_HEADER = struct.Struct("<Q")  # a frame: its length, then the pickled message


def _read_frame(stream) -> object | None:
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        return None  # the other side closed its end
    (size,) = _HEADER.unpack(head)
    body = stream.read(size)
    if len(body) < size:
        return None
    return pickle.loads(body)


def _frame(message: object) -> bytes:
    body = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    return _HEADER.pack(len(body)) + body


class WriterProcess:
    """An :class:`~biped_dcm.recording.writer.RrdWriter` in a child process.

    Every ``RrdWriter`` method can be called on it, with the same arguments (they must
    pickle). A writer process serves one recording at a time, any number in turn.

    Raises:
        OSError: the child could not be started.
    """

    def __init__(self) -> None:
        env = dict(os.environ, RUST_LOG=os.environ.get("RUST_LOG", "off"))
        # Its stderr is a pipe of ours, not our stderr: nothing else (a shell's pipe, a CI
        # step's capture) then waits for the child to end, and what it says before it
        # dies (a traceback) goes into our error message.
        self._child = subprocess.Popen(
            [sys.executable, "-m", "biped_dcm.recording.writer_process"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
        )
        self._outbox: queue.Queue[bytes | None] = queue.Queue()
        self._answers: queue.Queue[object] = queue.Queue()
        self._next_id = 0
        self._dead: str | None = None
        self._said: collections.deque[str] = collections.deque(maxlen=5)  # its last lines
        self._sender, _, self._listener = threads = [
            threading.Thread(target=target, daemon=True, name=f"rrd-writer-{name}")
            for target, name in ((self._send, "send"), (self._read, "read"), (self._listen, "err"))
        ]
        for thread in threads:
            thread.start()

    # ------------------------------------------------------------------ threads
    def _send(self) -> None:
        pipe = self._child.stdin
        while (frame := self._outbox.get()) is not None:
            try:
                pipe.write(frame)
                pipe.flush()
            except (BrokenPipeError, OSError, ValueError):
                self._ended()
                return
        try:
            pipe.close()
        except OSError:
            pass

    def _read(self) -> None:
        while (answer := _read_frame(self._child.stdout)) is not None:
            self._answers.put(answer)
        self._ended()

    def _listen(self) -> None:
        for line in self._child.stderr:
            self._said.append(line.decode(errors="replace").rstrip())

    def _ended(self) -> None:
        if self._dead is None:
            try:
                code = self._child.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                code = None
            self._listener.join(timeout=1.0)  # the rest of what it said
            said = next((x for x in reversed(self._said) if x), "")
            self._dead = f"the recording's writer process ended (exit code {code})" + (
                f": {said}" if said else ""
            )
        self._answers.put(None)

    # ------------------------------------------------------------------ calls
    def _call(self, name: str, args: tuple, wait: bool) -> None:
        if self._dead is not None:
            raise RuntimeError(self._dead)
        ask = None
        if wait:
            self._next_id += 1
            ask = self._next_id
        self._outbox.put(_frame((name, args, ask)))
        while ask is not None:
            answer = self._answers.get()  # a stop signal may interrupt this; fine
            if answer is None:
                raise RuntimeError(self._dead or "the recording's writer process ended")
            got, error = answer
            if got == ask:
                if error is not None:
                    raise RuntimeError(error)
                return

    @property
    def alive(self) -> bool:
        """Whether the child still serves (it has not ended, nor failed to be written to)."""
        return self._dead is None and self._child.poll() is None

    def flush(self, wait: bool) -> None:
        self._call("flush", (wait,), wait)

    def disconnect(self) -> None:
        self._call("disconnect", (), True)

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        return lambda *args: self._call(name, args, False)

    def close(self) -> None:
        """Let the child end: it finishes what it was sent (a recording still open is
        left as a partial file, as if this process had died) and exits on its own."""
        self._outbox.put(None)
        self._sender.join(timeout=10.0)


_started: WriterProcess | None = None
_started_by: int | None = None  # the pid of the process that started it


def prestart() -> None:
    """Start the writer process now (so that rerun's import overlaps this process's own),
    for the next :func:`take`, unless one started by this process still serves. Does
    nothing if it cannot be started (:func:`take` then gives ``None``: the recording is
    written in process)."""
    global _started, _started_by
    current = take()
    if current is None or not current.alive:
        try:
            _started = WriterProcess()
        except OSError:
            _started = None
        else:
            _started_by = os.getpid()
            atexit.register(_started.close)


def take() -> WriterProcess | None:
    """The writer process :func:`prestart` started in this process (the same one each
    time), or ``None``: also in a process forked from that one (``check``'s and the
    sweeps' workers), which has a copy of its pipes but not the threads that serve them."""
    return _started if _started is not None and _started_by == os.getpid() else None


# ---------------------------------------------------------------------- the child
def _serve() -> int:
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):  # the parent may have held them back
        signal.pthread_sigmask(signal.SIG_SETMASK, set())
    requests = sys.stdin.buffer
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # stray prints: to the parent's pipe

    from biped_dcm.recording.writer import RrdWriter  # imports rerun

    writer = RrdWriter()
    error: str | None = None  # the first failure since the last answer
    while (message := _read_frame(requests)) is not None:
        name, args, ask = message
        if error is None or name == "disconnect":
            try:
                getattr(writer, name)(*args)
            except Exception as exc:  # noqa: BLE001  (sent back, raised there)
                error = error or f"{type(exc).__name__}: {exc}"
        if ask is not None:
            answers.write(_frame((ask, error)))
            answers.flush()
            error = None
    writer.disconnect()  # the parent is gone: finish the file it was writing
    return 0


if __name__ == "__main__":
    code = _serve()
    # Everything is written: end at once, without the interpreter's teardown of rerun and
    # numpy (~0.3 s of CPU, on a machine the next run may already be using).
    sys.stderr.flush()
    os._exit(code)
