"""Interruption: SIGINT and SIGTERM stop a run at its next safe point instead of killing it.

While :class:`StopRequest` is active, the two signals only set a flag (the default SIGINT would
raise KeyboardInterrupt wherever Python happens to be). Because LAMMPS runs inside a C call that
releases the GIL, the main thread cannot react until that call returns; so the signal's wake-up
file descriptor is watched by a helper thread, which calls the registered callbacks at once (the
LAMMPS engine registers ``lammps.force_timeout``, LAMMPS's own clean "soft stop" of a run). The
engines check :attr:`StopRequest.signum` between chunks and stop there.
"""

from __future__ import annotations

import os
import signal
import threading


class StopRequest:
    """Context manager catching SIGINT/SIGTERM (main thread only; elsewhere it does nothing)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None
        self._callbacks = []
        self._old = {}
        self._active = False

    def on_signal(self, callback) -> None:
        """Call ``callback()`` from the watcher thread as soon as a signal arrives."""
        self._callbacks.append(callback)

    def remove(self, callback) -> None:
        if callback in self._callbacks:
            self._callbacks.remove(callback)

    def _handler(self, signum, frame):
        self.signum = self.signum or signum

    def _watch(self, fd):
        while True:
            try:
                data = os.read(fd, 16)
            except OSError:
                return
            if not data:
                return
            self.signum = self.signum or data[0]
            for cb in list(self._callbacks):
                try:
                    cb()
                except Exception:  # a callback must never kill the watcher
                    pass

    def __enter__(self):
        if threading.current_thread() is not threading.main_thread():
            return self
        self._r, self._w = os.pipe()
        os.set_blocking(self._w, False)
        self._old_fd = signal.set_wakeup_fd(self._w)
        for s in self.SIGNALS:
            self._old[s] = signal.signal(s, self._handler)
        self._thread = threading.Thread(target=self._watch, args=(self._r,), daemon=True)
        self._thread.start()
        self._active = True
        return self

    def __exit__(self, *exc):
        if not self._active:
            return False
        for s, old in self._old.items():
            signal.signal(s, old)
        signal.set_wakeup_fd(self._old_fd)
        os.close(self._w)  # ends the watcher's read
        self._thread.join(timeout=1.0)
        os.close(self._r)
        self._active = False
        return False

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def describe(self) -> str:
        return signal.Signals(self.signum).name if self.signum else "none"
