"""Ctrl-C for the command line: one interrupt, one clean exit (code 130), wherever it lands.

Python's own SIGINT handler raises KeyboardInterrupt wherever the main thread is, which loses it in
three places: inside an import of a C extension (pybind11 turns it into "ImportError: initialization
failed", which optional-import code then swallows), inside a destructor (printed as "Exception
ignored" and dropped), and in clean-up code hit by a second Ctrl-C. While a verb runs, `Interrupts`
replaces that handler:
- the first SIGINT raises KeyboardInterrupt, unless an import is running: then it is delivered the
  moment the main thread is out of every import (a watcher thread looks at its stack);
- an interrupt swallowed by a destructor is raised again in the main thread;
- later SIGINTs are ignored, so the clean-up (atomic writes, killing grid workers) is never cut short.
"""

from __future__ import annotations

import _thread
import signal
import sys
import threading
import time

_IMPORT_FRAMES = ("<frozen importlib._bootstrap>", "<frozen importlib._bootstrap_external>")
_WATCH_S = 0.02  # how often the watcher looks whether the main thread has left its imports


def _importing(frame) -> bool:
    """Whether `frame` or a caller of it is inside the import machinery."""
    while frame is not None:
        if frame.f_code.co_filename in _IMPORT_FRAMES:
            return True
        frame = frame.f_back
    return False


class Interrupts:
    """SIGINT handling for the duration of one CLI call (a context manager; main thread only).

    `final=True` (the `mjlearn` program itself) leaves SIGINT ignored on exit instead of restoring the
    previous handler: the outcome is decided, and interpreter shutdown must not be interrupted.
    """

    def __init__(self, final: bool = False) -> None:
        self.final = final
        self.received = False  # a SIGINT arrived
        self._raised = False  # KeyboardInterrupt was raised for it (and not swallowed)
        self._closed = False
        self._watcher: threading.Thread | None = None

    def _handler(self, signum, frame) -> None:
        if self._raised:
            return  # already stopping: let the clean-up finish
        self.received = True
        if _importing(frame):
            self._watch()  # raised here it could be lost: deliver it once the import is over
            return
        self._raised = True
        raise KeyboardInterrupt

    def checkpoint(self) -> None:
        """Raise the KeyboardInterrupt of a SIGINT that is still waiting for its imports to end."""
        if self.received and not self._raised:
            self._raised = True
            raise KeyboardInterrupt

    def _watch(self) -> None:
        if self._watcher is None or not self._watcher.is_alive():
            self._watcher = threading.Thread(target=self._deliver_after_imports, daemon=True)
            self._watcher.start()

    def _deliver_after_imports(self) -> None:
        main = threading.main_thread().ident
        while not self._closed and not self._raised:
            frame = sys._current_frames().get(main)
            if frame is not None and not _importing(frame):
                _thread.interrupt_main(signal.SIGINT)  # runs _handler in the main thread
                return
            time.sleep(_WATCH_S)

    def _unraisable(self, unraisable) -> None:
        if issubclass(unraisable.exc_type, KeyboardInterrupt):
            self._raised = False  # a destructor swallowed it: raise it again where it stops the work
            _thread.interrupt_main(signal.SIGINT)
            return
        self._previous_hook(unraisable)

    def __enter__(self) -> Interrupts:
        self._previous = signal.signal(signal.SIGINT, self._handler)
        self._previous_hook = sys.unraisablehook
        sys.unraisablehook = self._unraisable
        return self

    def __exit__(self, *exc) -> None:
        self._closed = True
        signal.signal(signal.SIGINT, signal.SIG_IGN if self.final else self._previous)
        sys.unraisablehook = self._previous_hook


def caused_by_interrupt(error: BaseException) -> bool:
    """Whether `error` was raised because of a KeyboardInterrupt (e.g. an ImportError wrapping one)."""
    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, KeyboardInterrupt):
            return True
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return False
