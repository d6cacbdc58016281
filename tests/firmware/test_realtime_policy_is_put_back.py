"""firmware.realtime_priority: the real-time loop's process runs SCHED_FIFO at SCHED_RT_PRIO
for the loop's duration and goes back to its previous policy after it (a test process that
ran the loop stays time-shared); a refusal is said, not raised. Each case runs in a child
process, so this test process's own policy is never touched."""

import multiprocessing
import os

import pytest

from firmware.realtime_priority import realtime_policy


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
