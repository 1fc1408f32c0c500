"""Real-time setup of the loop thread and absolute-deadline sleeping.

Each facility (SCHED_FIFO, mlockall, frozen GC, CPU affinity) is tried on its
own; whatever is not permitted is named in ONE warning and the loop runs
best-effort. ``RealtimeSetup.restore`` undoes what was applied, so a test or a
second run in the same process is left as it found it.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from acrobot_hil.config.runtime import Scheduling

_MCL_CURRENT, _MCL_FUTURE = 1, 2
_CLOCK_MONOTONIC, _TIMER_ABSTIME = 1, 1


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _load_libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError:
        return None


_LIBC = _load_libc()
# clock_nanosleep on CLOCK_MONOTONIC with TIMER_ABSTIME sleeps to the deadline itself, so
# wake-up error never accumulates; ctypes releases the GIL for the call.
_NANOSLEEP = getattr(_LIBC, "clock_nanosleep", None) if _LIBC is not None and os.name == "posix" else None
# Must match the clock clock_nanosleep sleeps on: time.monotonic_ns is CLOCK_MONOTONIC on Linux.
_ABS_SLEEP_OK = _NANOSLEEP is not None and time.get_clock_info("monotonic").implementation.startswith(
    "clock_gettime(CLOCK_MONOTONIC"
)


def sleep_until(deadline_ns: int, spin_ns: int = 0) -> None:
    """Sleep until ``time.monotonic_ns() >= deadline_ns`` (absolute). A signal cuts the sleep short,
    so the caller's signal handler runs promptly; the caller re-checks its own stop flag."""
    target = deadline_ns - spin_ns
    if target > time.monotonic_ns():
        if _ABS_SLEEP_OK and _NANOSLEEP is not None:
            ts = _Timespec(target // 1_000_000_000, target % 1_000_000_000)
            _NANOSLEEP(_CLOCK_MONOTONIC, _TIMER_ABSTIME, ctypes.byref(ts), None)
        else:
            remaining = (target - time.monotonic_ns()) / 1e9
            if remaining > 0:
                time.sleep(remaining)
    if spin_ns:
        while time.monotonic_ns() < deadline_ns:
            pass


@dataclass
class RealtimeSetup:
    applied: list[str] = field(default_factory=list)
    unavailable: list[str] = field(default_factory=list)
    _old_policy: tuple[int, int] | None = None
    _old_affinity: set[int] | None = None
    _locked: bool = False
    _gc_was_enabled: bool = False
    _gc_frozen: bool = False

    def warning(self) -> str | None:
        if not self.unavailable:
            return None
        return "real-time setup not permitted (" + "; ".join(self.unavailable) + "); running best-effort"

    def restore(self) -> None:
        if self._gc_frozen:
            gc.unfreeze()
            if self._gc_was_enabled:
                gc.enable()
            self._gc_frozen = False
        if self._locked and _LIBC is not None:
            _LIBC.munlockall()
            self._locked = False
        if self._old_affinity is not None:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(0, self._old_affinity)
            self._old_affinity = None
        if self._old_policy is not None:
            policy, prio = self._old_policy
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, policy, os.sched_param(prio))
            self._old_policy = None


def setup_realtime(cfg: Scheduling, warn: Callable[[str], None] | None = None) -> RealtimeSetup:
    """Apply what ``cfg`` asks for to the calling thread; call ``warn`` once with what was refused."""
    setup = RealtimeSetup()
    if not cfg.realtime:
        return setup
    if hasattr(os, "sched_setscheduler"):
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.priority))
            setup._old_policy = old
            setup.applied.append(f"SCHED_FIFO {cfg.priority}")
        except OSError as err:
            setup.unavailable.append(f"SCHED_FIFO: {err.strerror or err}")
    else:
        setup.unavailable.append("SCHED_FIFO: not supported on this OS")
    if cfg.cpu is not None:
        try:
            old_aff = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {cfg.cpu})
            setup._old_affinity = old_aff
            setup.applied.append(f"CPU {cfg.cpu}")
        except (OSError, AttributeError) as err:
            setup.unavailable.append(f"CPU affinity {cfg.cpu}: {getattr(err, 'strerror', None) or err}")
    if cfg.lock_memory:
        if _LIBC is not None and _LIBC.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            setup._locked = True
            setup.applied.append("mlockall")
        else:
            errno = ctypes.get_errno()
            setup.unavailable.append(f"mlockall: {os.strerror(errno) if errno else 'libc not found'}")
    if cfg.freeze_gc:
        # Collect once, then move every live object out of the collector's sight and stop it:
        # no collection pause can land inside a cycle.
        gc.collect()
        setup._gc_was_enabled = gc.isenabled()
        gc.freeze()
        gc.disable()
        setup._gc_frozen = True
        setup.applied.append("frozen GC")
    message = setup.warning()
    if message and warn is not None:
        warn(message)
    return setup


def promote_threads(names: tuple[str, ...], priority: int, setup: RealtimeSetup) -> list[str]:
    """Give this process's helper threads (by name) SCHED_FIFO just below the loop.

    Only done when the loop itself got SCHED_FIFO. Why: a helper thread holding the GIL while
    the OS preempts it for unrelated load would block the real-time loop (priority inversion
    through the GIL); at FIFO the whole process outranks ordinary load. Returns what was promoted.
    """
    if not any(a.startswith("SCHED_FIFO") for a in setup.applied):
        return []
    done: list[str] = []
    for thread in threading.enumerate():
        if thread.name in names and thread.native_id is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(thread.native_id, os.SCHED_FIFO, os.sched_param(max(1, priority)))
                done.append(thread.name)
    return done
