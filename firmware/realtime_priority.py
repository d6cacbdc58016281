"""The real-time loop's process under the kernel's real-time policy, for the duration.

Why. On a machine shared with the plant (and, in the suite, with other tests), the firmware's
tasks are preempted by time-shared processes: in ``lta bench loop``'s real-time run the
control task's longest run was 2.3 ms of wall time for 1.3 ms of its own CPU time, and a
task overran its budget on time that was not its own. ArduPilot's Linux HAL runs its main
loop under ``SCHED_FIFO`` (``APM_LINUX_MAIN_PRIORITY`` 12 in
``libraries/AP_HAL_Linux/Scheduler.cpp``), above every time-shared process and below its own
timer and bus threads; so does this loop, at ``SCHED_RT_PRIO``.

The loop sleeps between its ticks (about 5 % of a core), so a FIFO loop does not take a
core from the machine (and where the kernel's real-time throttling is on, it bounds a FIFO
process besides). It does not help a task that blocks in the kernel (a file flush) or a
host that stalls the machine itself: measured in tools/README.md. Where the policy is
refused (no ``CAP_SYS_NICE``, or a platform without it), the loop runs as before and says
so once. The previous policy is put back when the loop ends: a test that runs the loop in
its own process goes on time-shared.
"""

from __future__ import annotations

import contextlib
import os

#: ArduPilot's Linux main-loop priority (Scheduler.cpp's APM_LINUX_MAIN_PRIORITY)
ARDUPILOT_MAIN_PRIORITY = 12


@contextlib.contextmanager
def realtime_policy(priority: int, note=lambda text: None):
    """``SCHED_FIFO`` at ``priority`` (1-99) for the block; 0 leaves the policy alone.

    Parameters
    ----------
    priority : int
        The FIFO priority, 0 (off) or 1-99.
    note : callable
        ``note(text)``: told what was done, once (the firmware's event log).

    Yields
    ------
    str
        What the block runs under: ``"SCHED_FIFO <p>"``, ``"time-shared"`` (0) or
        ``"time-shared (SCHED_FIFO refused: <reason>)"``.
    """
    priority = int(priority)
    if not 0 <= priority <= 99:
        raise ValueError(f"priority: expected 0 (off) or a FIFO priority 1-99, got {priority}")
    if priority == 0 or not hasattr(os, "sched_setscheduler"):
        yield "time-shared"
        return
    old_policy, old_param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:  # EPERM without CAP_SYS_NICE: run as before, and say so
        what = f"time-shared (SCHED_FIFO refused: {exc.strerror or exc})"
        note(what)
        yield what
        return
    what = f"SCHED_FIFO {priority}"
    note(what)
    try:
        yield what
    finally:
        os.sched_setscheduler(0, old_policy, old_param)


__all__ = ["ARDUPILOT_MAIN_PRIORITY", "realtime_policy"]
