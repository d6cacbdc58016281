"""Fixed-rate task scheduler with per-task accounting, after ArduPilot's AP_Scheduler.

A task table lists each task's function, rate, time budget and priority. Every loop tick
(one control period) runs the tasks that are due, highest priority first, and counts:

* **overrun** (per task): the task ran longer than its budget;
* **slip** (per task): the task started one loop period or more after it was due (it was
  starved by the tasks ahead of it in a real-time tick, or the whole loop was late);
* **loop overrun**: the loop's work took longer than the period;
* **missed deadline** (loop slip): the tick started one period or more after its due time
  (real-time mode; in lockstep the tick time comes from the sync frame and is never late);
* **load**: time spent in each task, and in all of them, over the time elapsed.

Scheduling time (``now_us``) is supplied by the caller: simulated time in lockstep, a
monotonic clock in real time. Execution time is measured with ``exec_clock`` (default
``time.perf_counter_ns``), which tests replace with a fake clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass
class Task:
    """One row of the task table."""

    name: str
    fn: Callable[[int], None]  # called with the tick's time in microseconds
    rate_hz: float
    budget_us: int
    priority: int = 0  # lower runs first

    # Accounting (filled by the scheduler).
    runs: int = 0
    overruns: int = 0
    slips: int = 0
    total_us: float = 0.0
    max_us: float = 0.0
    max_at_us: int | None = None  # the tick (scheduling time) of the longest run
    cpu_max_us: float | None = None  # longest run in CPU time (``cpu_clock``), if kept
    next_due_us: int | None = None


@dataclass
class LoopStats:
    ticks: int = 0
    loop_overruns: int = 0
    missed_deadlines: int = 0
    busy_us: float = 0.0
    max_loop_us: float = 0.0
    first_tick_us: int | None = None
    last_tick_us: int | None = None
    jitter_us: list = field(default_factory=list)  # start lateness per tick (real time only)


class Scheduler:
    """Runs a task table at a fixed loop rate.

    Parameters
    ----------
    tasks : list of Task
    loop_rate_hz : float
        The control rate; every task rate must divide it.
    exec_clock : callable returning ns, optional
        Clock used to measure execution time (fake it in tests).
    record_jitter : bool
        Keep the per-tick start lateness (for real-time jitter statistics).
    cpu_clock : callable returning ns, optional
        A CPU-time clock of the loop's thread (``time.thread_time_ns``): each task's
        longest run is then kept in CPU time too (``cpu_max_us``), which a preemption by
        another process does not lengthen (execution time by ``exec_clock`` includes it).
    """

    def __init__(
        self,
        tasks: list[Task],
        loop_rate_hz: float,
        exec_clock: Callable[[], int] = time.perf_counter_ns,
        record_jitter: bool = False,
        cpu_clock: Callable[[], int] | None = None,
    ):
        if loop_rate_hz <= 0:
            raise ValueError(f"loop_rate_hz: expected > 0, got {loop_rate_hz}")
        for t in tasks:
            if t.rate_hz <= 0 or t.rate_hz > loop_rate_hz:
                raise ValueError(
                    f"task {t.name}: rate {t.rate_hz} Hz must be in (0, {loop_rate_hz}] Hz"
                )
        self.tasks = sorted(tasks, key=lambda t: t.priority)
        self.period_us = 1e6 / loop_rate_hz
        self.exec_clock = exec_clock
        self.record_jitter = record_jitter
        self.cpu_clock = cpu_clock
        self.stats = LoopStats()

    def tick(self, now_us: int, due_us: int | None = None) -> None:
        """Run one loop tick at scheduling time ``now_us``.

        ``due_us`` is when this tick should have started (real time); a tick starting one
        period or more late is a missed deadline. In lockstep leave it None.
        """
        st = self.stats
        if st.first_tick_us is None:
            st.first_tick_us = now_us
        st.last_tick_us = now_us
        st.ticks += 1
        if due_us is not None:
            late = now_us - due_us
            if late >= self.period_us:
                st.missed_deadlines += 1
            if self.record_jitter:
                st.jitter_us.append(late)
        # the loop's constants in locals, each task's due time in one (a tick runs every
        # period; the same arithmetic)
        clock, cpu, period = self.exec_clock, self.cpu_clock, self.period_us
        half_period = 0.5 * period
        horizon = now_us + half_period
        loop_start = clock()
        for task in self.tasks:
            due = task.next_due_us
            if due is None:
                task.next_due_us = due = now_us
            elif horizon < due:
                continue
            c0 = cpu() if cpu is not None else 0
            t0 = clock()
            # When the task starts, in scheduling time. In real time the work of the tasks
            # before it in this tick delays it too (a task starved by a long one ahead of it
            # starts late); in lockstep simulated time stands still within a tick.
            start_us = now_us if due_us is None else now_us + (t0 - loop_start) / 1000.0
            if start_us - due >= period:
                task.slips += 1
            task.fn(now_us)
            dt_us = (clock() - t0) / 1000.0
            if cpu is not None:
                c_us = (cpu() - c0) / 1000.0
                if task.cpu_max_us is None or c_us > task.cpu_max_us:
                    task.cpu_max_us = c_us
            task.runs += 1
            task.total_us += dt_us
            if dt_us > task.max_us:
                task.max_us, task.max_at_us = dt_us, now_us
            if dt_us > task.budget_us:
                task.overruns += 1
            # Next due time on the task's own grid, skipping missed slots (counted as slips).
            interval = 1e6 / task.rate_hz
            due += interval
            while due + half_period <= now_us:
                due += interval
            task.next_due_us = due
        loop_us = (clock() - loop_start) / 1000.0
        st.busy_us += loop_us
        if loop_us > st.max_loop_us:
            st.max_loop_us = loop_us
        if loop_us > period:
            st.loop_overruns += 1

    @property
    def elapsed_us(self) -> float:
        st = self.stats
        if st.first_tick_us is None:
            return 0.0
        return st.last_tick_us - st.first_tick_us + self.period_us

    def load(self) -> float:
        """Fraction of the elapsed time spent running tasks (0..1+)."""
        el = self.elapsed_us
        return self.stats.busy_us / el if el > 0 else 0.0

    def jitter(self) -> dict | None:
        """Statistics of the recorded start lateness (real time with ``record_jitter``):
        of the lateness itself (tick start minus due time) and of the loop period's
        deviation from its nominal value (|start_k - start_k-1 - period|), in us: median,
        99th percentile, maximum. None when nothing was recorded."""
        late = self.stats.jitter_us
        if not late:
            return None
        # start_k - start_k-1 - period = late_k - late_k-1
        dev = [abs(late[i] - late[i - 1]) for i in range(1, len(late))]

        def pct(values, q):
            v = sorted(values)
            return float(v[min(len(v) - 1, int(round(q * (len(v) - 1))))]) if v else 0.0

        return {
            "ticks": len(late),
            "late_median_us": pct(late, 0.5),
            "late_p99_us": pct(late, 0.99),
            "late_max_us": float(max(late)),
            "period_dev_median_us": pct(dev, 0.5),
            "period_dev_p99_us": pct(dev, 0.99),
            "period_dev_max_us": float(max(dev)) if dev else 0.0,
        }

    def report(self) -> dict:
        """Per-task and loop counters, machine-readable (and the jitter statistics, when
        recorded)."""
        el = self.elapsed_us
        st = self.stats
        out = {
            "ticks": st.ticks,
            "elapsed_us": el,
            "period_us": self.period_us,
            "load": self.load(),
            "loop_overruns": st.loop_overruns,
            "missed_deadlines": st.missed_deadlines,
            "max_loop_us": st.max_loop_us,
            "tasks": {
                t.name: {
                    "rate_hz": t.rate_hz,
                    "budget_us": t.budget_us,
                    "priority": t.priority,
                    "runs": t.runs,
                    "overruns": t.overruns,
                    "slips": t.slips,
                    "avg_us": t.total_us / t.runs if t.runs else 0.0,
                    "max_us": t.max_us,
                    "max_at_s": None if t.max_at_us is None else t.max_at_us * 1e-6,
                    "cpu_max_us": t.cpu_max_us,
                    "load": t.total_us / el if el > 0 else 0.0,
                }
                for t in self.tasks
            },
        }
        jit = self.jitter()
        if jit is not None:
            out["jitter"] = jit
        return out
