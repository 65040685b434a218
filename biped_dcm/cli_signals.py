"""The stop signals of the command line: SIGINT, SIGTERM and SIGHUP all stop a run the
way Ctrl-C does (``KeyboardInterrupt``, exit code 128 + the signal's number), once; the
results and the recording of what ran are still written."""

from __future__ import annotations

import signal

#: Signals that stop a run the way Ctrl-C does (exit code 128 + the signal's number).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


_stopping = False


def on_stop_signal(signum, frame) -> None:
    # The first signal stops the run; later ones are ignored so the results and the
    # recording of what ran can still be written.
    global _stopping
    if _stopping:
        return
    _stopping = True
    # SIGINT, SIGTERM and SIGHUP all raise KeyboardInterrupt, where the program is, like
    # Ctrl-C; ``signum`` gives the exit code (128 + it).
    exc = KeyboardInterrupt(signal.Signals(signum).name)
    exc.signum = signum
    raise exc


def hold_signals() -> object:
    """Hold the stop signals back (they stay pending) until :func:`release_signals`:
    around imports, which an exception raised halfway through could leave
    half-initialised. Returns the mask to restore."""
    if not hasattr(signal, "pthread_sigmask"):
        return None
    return signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)


def release_signals(mask: object = None) -> None:
    """Deliver the held stop signals (the handler raises here if one came)."""
    if hasattr(signal, "pthread_sigmask"):
        if mask is None:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
        else:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def install_stop_handlers() -> None:
    global _stopping
    _stopping = False
    for sig in STOP_SIGNALS:
        try:
            signal.signal(sig, on_stop_signal)
        except ValueError:  # not the main thread (an embedding application): leave them
            return


def restore_handlers() -> None:
    for sig, handler in zip(
        STOP_SIGNALS, (signal.default_int_handler, signal.SIG_DFL, signal.SIG_DFL), strict=True
    ):
        try:
            signal.signal(sig, handler)
        except ValueError:
            return


def ignore_all() -> None:
    """From here on every stop signal is ignored (the process is about to end with its
    results written; also while the interpreter shuts down)."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
