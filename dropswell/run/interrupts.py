"""SIGINT and SIGTERM, handled alike (docs/interface.md, "Signals").

A batch system or ``timeout`` stops a job with SIGTERM, a terminal with SIGINT
(Ctrl-C); both must leave the same files. :func:`install` makes SIGTERM raise
:class:`KeyboardInterrupt` like SIGINT (its default would end the process at
once: no ``finally`` block, temporary files left behind). Inside
:func:`deferred` (a model solving, a run writing its files) the first signal is
only recorded: the model stops at its next report (:attr:`requested`, read by
``RunOptions.stop``) and the run keeps its last good state; a second signal
raises at once.
"""

from __future__ import annotations

import contextlib
import signal
import threading

# exit status of a command stopped by a signal: 128 + the signal's number (the shell's convention)
EXIT_STATUS = {"SIGINT": 130, "SIGTERM": 143}
_HANDLED = ("SIGINT", "SIGTERM")


class _State:
    requested: str | None = None  # the name of the signal that asked to stop (None: none)
    arrived: str | None = None  # the same, learnt by the wake-up thread while the main thread is in compiled code
    depth = 0  # nesting of deferred()
    notice = None  # callable(str): told once when a stop is deferred
    wakeup = None  # (reading socket, writing socket, previous wake-up fd)


_state = _State()


def requested() -> str | None:
    """The signal that asked the current command to stop, or None. Also while the main
    thread runs compiled code (a level-2 segment without the GIL): Python's handler runs
    only when it returns, but the signal's number reaches a wake-up socket at once
    (:func:`signal.set_wakeup_fd`), read by a thread of this module."""
    return _state.requested or _state.arrived


def _read_wakeups(reader) -> None:
    while True:
        try:
            data = reader.recv(64)
        except OSError:
            return
        if not data:
            return
        for number in data:
            try:
                name = signal.Signals(number).name
            except ValueError:
                continue
            if name in _HANDLED and _state.arrived is None:
                _state.arrived = name
                if _state.depth > 0 and _state.requested is None:
                    _tell(name)


def _start_wakeups() -> None:
    import socket

    if _state.wakeup is not None or not hasattr(signal, "set_wakeup_fd"):
        return
    try:
        reader, writer = socket.socketpair()
        writer.setblocking(False)
        previous = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    except (OSError, ValueError):  # pragma: no cover - no sockets, or not the main thread
        return
    _state.wakeup = (reader, writer, previous)
    threading.Thread(target=_read_wakeups, args=(reader,), name="dropswell-signals", daemon=True).start()


def _stop_wakeups() -> None:
    if _state.wakeup is None:
        return
    reader, writer, previous = _state.wakeup
    _state.wakeup = None
    try:
        signal.set_wakeup_fd(previous)
    except (OSError, ValueError):  # pragma: no cover
        pass
    for end in (writer, reader):
        end.close()


def _tell(name: str) -> None:
    if _state.notice is not None:
        _state.notice(name)


def _handler(number, frame):
    name = signal.Signals(number).name
    if _state.depth > 0 and _state.requested is None:
        _state.requested = name
        if _state.arrived is None:  # (else the wake-up thread told already)
            _tell(name)
        _state.arrived = _state.arrived or name
        return
    _state.requested = _state.requested or name
    raise KeyboardInterrupt(name)


def install(notice=None) -> None:
    """Handle SIGINT and SIGTERM alike (main thread only; a no-op elsewhere). ``notice(name)``
    is told the signal's name when a first signal is deferred."""
    if threading.current_thread() is not threading.main_thread():
        return
    _state.requested = _state.arrived = None
    _state.notice = notice
    for name in _HANDLED:
        number = getattr(signal, name, None)
        if number is not None:
            try:
                signal.signal(number, _handler)
            except (OSError, ValueError):  # pragma: no cover - a platform without it
                pass
    _start_wakeups()


def uninstall() -> None:
    """Back to the defaults (for callers that use :func:`install` in-process, e.g. tests)."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if hasattr(signal, "SIGTERM"):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _stop_wakeups()
    _state.requested = _state.arrived = None
    _state.notice = None
    _state.depth = 0


@contextlib.contextmanager
def deferred():
    """A block in which the first signal only asks to stop (see the module docstring)."""
    _state.depth += 1
    try:
        yield
    finally:
        _state.depth -= 1


def exit_status(error: BaseException | None = None) -> int:
    """130 for SIGINT, 143 for SIGTERM."""
    name = requested() or (str(error) if error is not None and str(error) in EXIT_STATUS else "SIGINT")
    return EXIT_STATUS.get(name, 130)
