"""Children of a fleet run die with their orchestrator, even when it is SIGKILLed.

`radswarm demo` and `radswarm fleet up` start every service in its own session (so that Ctrl-C
reaches only the orchestrator, which stops them in order). If the orchestrator is killed
outright, nothing would stop them: fifty orphans holding ports and devices. Linux's
`PR_SET_PDEATHSIG` makes the kernel send the child a signal when its parent dies. It has to be
set in the child; doing it in `preexec_fn` would run Python between fork and exec in a process
with Zenoh threads, which is unsafe, so the orchestrator passes its pid in
`RADSWARM_PARENT_PID` and the child sets it first thing (`radswarm`'s entry point).

The signal is SIGTERM, so a service still shuts down cleanly (token withdrawn, session closed,
the recorder's products written). The kernel ties the signal to the *thread* that forked: the
orchestrator must start children from its main thread (it does: from the event loop).
"""

from __future__ import annotations

import ctypes
import os
import signal
from collections.abc import Mapping

PARENT_PID_ENV = "RADSWARM_PARENT_PID"
_PR_SET_PDEATHSIG = 1


def child_environment() -> dict[str, str]:
    """What an orchestrator adds to a child's environment so the child dies with it."""
    return {PARENT_PID_ENV: str(os.getpid())}


def die_with_parent(environ: Mapping[str, str]) -> None:
    """In a child started with `child_environment()`: SIGTERM when the parent dies.

    Does nothing without the variable (systemd units, a user's shell). If the parent is
    already gone (it died between fork and this call), the child stops at once.
    """
    value = environ.get(PARENT_PID_ENV)
    if not value:
        return
    try:
        parent_pid = int(value)
    except ValueError:
        raise SystemExit(f"{PARENT_PID_ENV}={value!r} is not a process id") from None
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
        errno = ctypes.get_errno()
        raise OSError(errno, f"prctl(PR_SET_PDEATHSIG): {os.strerror(errno)}")
    if os.getppid() != parent_pid:
        os.kill(os.getpid(), signal.SIGTERM)
