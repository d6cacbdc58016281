"""firmware.realtime_priority: the real-time loop's process runs SCHED_FIFO at SCHED_RT_PRIO
for the loop's duration, every thread of it, and goes back to its previous policy after it
(a test process that ran the loop stays time-shared); a refusal is said, not raised. Each
case runs in a child process, so this test process's own policy is never touched. The CPU
wake-up latency request (SCHED_CPU_LAT) is held for the block and withdrawn after it."""

import multiprocessing
import os
import struct
import threading
from pathlib import Path

import pytest

from firmware.realtime_priority import CPU_LATENCY_DEVICE, cpu_latency_request, realtime_policy


def _in_child(priority, drop_privilege, queue):
    notes = []
    if drop_privilege:  # a process without CAP_SYS_NICE (an unprivileged CI runner)
        os.setresuid(65534, 65534, 65534)
    before = os.sched_getscheduler(0)
    with realtime_policy(priority, notes.append) as what:
        inside = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    queue.put((what, notes, before, inside, os.sched_getscheduler(0)))


def _run(priority, drop_privilege=False):
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_in_child, args=(priority, drop_privilege, q))
    p.start()
    out = q.get(timeout=30)
    p.join(30)
    return out


def _fifo_allowed() -> bool:
    try:
        what, *_ = _run(1)
    except Exception:
        return False
    return what.startswith("SCHED_FIFO")


def test_zero_leaves_the_policy_alone():
    what, notes, before, inside, after = _run(0)
    assert what == "time-shared" and notes == []
    assert inside[0] == before == after


def test_fifo_for_the_block_then_the_old_policy():
    if not _fifo_allowed():  # the refusal path below is then what this machine runs
        what, notes, before, inside, after = _run(12)
        assert what.startswith("time-shared (SCHED_FIFO refused") and notes == [what]
        return
    what, notes, before, inside, after = _run(12)
    assert what == "SCHED_FIFO 12" and notes == [what]
    assert inside == (os.SCHED_FIFO, 12)
    assert before == after == os.SCHED_OTHER


@pytest.mark.skipif(os.geteuid() != 0, reason="dropping root needs root")
def test_refused_without_the_privilege_and_said():
    what, notes, before, inside, after = _run(12, drop_privilege=True)
    assert what.startswith("time-shared (SCHED_FIFO refused")
    assert notes == [what]
    assert inside[0] == before == after


def test_priority_out_of_range_named():
    with pytest.raises(ValueError, match="priority: expected 0 .* 1-99, got 100"):
        with realtime_policy(100):
            pass


def _thread_in_child(queue):
    """A thread started before the block (as the CAN relay's flusher is): its policy
    inside the block and after it."""
    started, go_on = threading.Event(), threading.Event()
    tid = []

    def worker():
        tid.append(threading.get_native_id())
        started.set()
        go_on.wait(10)

    t = threading.Thread(target=worker, daemon=True)
    t.start()
    started.wait(10)
    with realtime_policy(12) as what:
        inside = os.sched_getscheduler(tid[0])
    after = os.sched_getscheduler(tid[0])
    go_on.set()
    t.join(10)
    queue.put((what, inside, after))


def test_a_thread_started_before_the_block_is_fifo_too():
    if not _fifo_allowed():
        pytest.fail("SCHED_FIFO refused on this machine: the case cannot be shown here")
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_thread_in_child, args=(q,))
    p.start()
    what, inside, after = q.get(timeout=30)
    p.join(30)
    # left time-shared, a thread the loop waits on (a lock it holds) inverts the priority
    assert what == "SCHED_FIFO 12"
    assert inside == os.SCHED_FIFO
    assert after == os.SCHED_OTHER


def test_the_latency_request_is_written_as_a_native_s32_and_withdrawn(tmp_path):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    notes = []
    with cpu_latency_request(25, notes.append, device=str(device)) as what:
        assert device.read_bytes() == struct.pack("=i", 25)
    assert what == "cpu latency 25 us" and notes == [what]


def test_no_request_for_minus_one_and_a_missing_device_is_said(tmp_path):
    device = tmp_path / "absent"
    with cpu_latency_request(-1, device=str(device)) as what:
        assert what == "no cpu latency request"
    notes = []
    with cpu_latency_request(0, notes.append, device=str(device)) as what:
        pass
    assert what.startswith(f"no cpu latency request ({device}:") and notes == [what]


def test_latency_out_of_range_named():
    with pytest.raises(ValueError, match="latency_us: expected -1 .* got -2"):
        with cpu_latency_request(-2):
            pass


def _kernel_latency() -> int:
    with open(CPU_LATENCY_DEVICE, "rb") as f:
        return struct.unpack("=i", f.read(4))[0]


def _holding_the_device() -> bool:
    """Whether this process has the PM QoS file open (its request stands while it does)."""
    fds = Path("/proc/self/fd")
    return any(os.path.realpath(fds / fd) == CPU_LATENCY_DEVICE for fd in os.listdir(fds))


@pytest.mark.skipif(not os.access(CPU_LATENCY_DEVICE, os.W_OK), reason="no PM QoS device here")
def test_the_kernel_holds_the_request_for_the_block_only():
    # The kernel keeps the least of all requests, so another process's real-time loop may
    # hold one too (the suite runs on two workers): inside, 0 is the least whatever else
    # is held; after, the request is gone when this process no longer has the file open.
    assert not _holding_the_device()
    with cpu_latency_request(0):
        assert _kernel_latency() == 0
        assert _holding_the_device()
    assert not _holding_the_device()
