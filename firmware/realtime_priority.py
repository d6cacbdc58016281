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
host that stalls the machine itself: measured in tools/README.md. The idle CPUs' wake-up
latency is the other half (:func:`cpu_latency_request`, ``SCHED_CPU_LAT``). Where the policy is
refused (no ``CAP_SYS_NICE``, or a platform without it), the loop runs as before and says
so once. The previous policy is put back when the loop ends: a test that runs the loop in
its own process goes on time-shared.
"""

from __future__ import annotations

import contextlib
import os
import struct
import threading

#: ArduPilot's Linux main-loop priority (Scheduler.cpp's APM_LINUX_MAIN_PRIORITY)
ARDUPILOT_MAIN_PRIORITY = 12

#: The kernel's CPU wake-up latency request (PM QoS): held while the file stays open
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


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
    old, done = {}, []
    try:
        for tid in _threads():
            try:
                old[tid] = os.sched_getscheduler(tid), os.sched_getparam(tid)
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:  # a thread that ended since it was listed
                continue
            done.append(tid)
    except OSError as exc:  # EPERM without CAP_SYS_NICE: run as before, and say so
        _put_back(done, old)
        what = f"time-shared (SCHED_FIFO refused: {exc.strerror or exc})"
        note(what)
        yield what
        return
    what = f"SCHED_FIFO {priority}"
    note(what if len(done) == 1 else f"{what} ({len(done)} threads)")
    try:
        yield what
    finally:
        _put_back(done, old)


@contextlib.contextmanager
def cpu_latency_request(latency_us: int, note=lambda text: None, device=CPU_LATENCY_DEVICE):
    """Ask the kernel to keep the CPUs' wake-up latency at most ``latency_us`` for the
    block (a PM QoS request, as ``cyclictest`` makes by default); -1 makes none.

    Why. Between ticks the loop sleeps, the idle CPU halts, and waking it again costs
    what the idle state (on a virtual machine, the host) takes to come back: in
    ``lta bench loop``'s real-time run, periods several ms late on a quiet machine.
    With 0 the idle loop polls instead of halting. It costs idle power, not the other
    processes' time: a polling idle CPU runs whatever becomes runnable at once.

    Parameters
    ----------
    latency_us : int
        The request, µs (0: poll), or -1 for none.
    note : callable
        ``note(text)``: told what was done, once.
    device : str
        The PM QoS file (a test passes another).

    Yields
    ------
    str
        ``"cpu latency <n> us"``, ``"no cpu latency request"`` (-1) or
        ``"no cpu latency request (<device>: <reason>)"``.
    """
    latency_us = int(latency_us)
    if latency_us < -1:
        raise ValueError(f"latency_us: expected -1 (none) or a latency >= 0 us, got {latency_us}")
    if latency_us == -1:
        yield "no cpu latency request"
        return
    try:
        fd = os.open(device, os.O_WRONLY)
    except OSError as exc:  # no PM QoS (another platform), or no permission
        what = f"no cpu latency request ({device}: {exc.strerror or exc})"
        note(what)
        yield what
        return
    try:
        os.write(fd, struct.pack("=i", latency_us))  # the kernel reads a native s32
        what = f"cpu latency {latency_us} us"
        note(what)
        yield what
    finally:
        os.close(fd)  # closing the file withdraws the request


def _threads() -> list[int]:
    """The process's threads (``/proc/self/task``; the calling thread first), or the
    calling thread alone where there is no procfs. Why all of them: a thread left
    time-shared that the loop waits on (the CAN relay's flusher holding the interpreter's
    lock or the send lock) makes the FIFO loop wait for the time-shared processes it was
    put above, a priority inversion."""
    me = threading.get_native_id()
    try:
        others = [int(t) for t in os.listdir("/proc/self/task") if int(t) != me]
    except OSError:
        others = []
    return [me, *sorted(others)]


def _put_back(tids, old) -> None:
    for tid in tids:
        policy, param = old[tid]
        try:
            os.sched_setscheduler(tid, policy, param)
        except OSError:  # a thread that ended meanwhile
            pass


__all__ = [
    "ARDUPILOT_MAIN_PRIORITY",
    "CPU_LATENCY_DEVICE",
    "cpu_latency_request",
    "realtime_policy",
]
