"""``lta bench``: speed figures, each with its baseline measured in the same run.

``lta bench plant``: simulated seconds per wall second of the plant alone (compiled RK4 at
the default step) against the same model integrated by scipy's ``solve_ivp`` (RK45,
rtol 1e-6); numba's compilation time is reported on its own line, not in the run.

``lta bench loop``: the closed loop (firmware + plant) on the default scenario
(``plant_sim/scenarios/paper.toml``, extended to 600 s), in lockstep: simulated seconds per wall
second in one process (the in-process bus with its light frames; its baselines the same
loop over python-can's ``virtual`` bus, which it replaced, and over the in-process bus
carrying ``can.Message`` frames, its path before the light frames; and the turbulence
envelope's kept configuration at 25 m/s, with its layers and, its baseline, the law alone)
and as two processes
over each embedded hub, the relay
(``tools/rig/can_relay.py``, the default) and python-can-remote (its baseline), in the same
run, with the CPU time of the hub process, of the firmware and plant processes and of the
launcher (which records the trace) per simulated second (wall time is the machine's load
as much as the loop's; CPU time is not); then a real-time run over the relay (``lta hil
--realtime``, at least 60 s) and the firmware's own scheduler report of it: the loop
period's jitter (median, p99, maximum; from the per-tick start lateness the scheduler
records in real time) and the overruns and missed deadlines, the control task's longest
run (and when it was) against its budget, and the garbage collector's slot.

``lta bench campaign``: a small campaign's runs per second one after the other in one
process (the baseline) and on Dask with 1 and with 2 worker processes, in the same run;
simulated seconds per wall second per worker and the speed-up of 2 workers over 1.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from plant_sim.dynamics import derivative
from plant_sim.integrator import DEFAULT_STEP, integrate
from plant_sim.scenario import SCENARIO_DIR
from plant_sim.state import THETA
from plant_sim.trim import trim
from plant_sim.vehicle import load_vehicle
from tools.cli_args import positive_float, positive_int
from tools.experiments.turbulence import KEPT_GAINS, KEPT_LAYERS, KEPT_PITCH


def bench_plant(duration: float = 300.0, baseline_duration: float = 20.0, repeats: int = 3) -> dict:
    """Measure the plant's speed (best of ``repeats``) and the solve_ivp baseline."""
    tr = trim(load_vehicle(), 8.0, 150.0, math.radians(10.0))
    x0 = tr.state.copy()
    x0[THETA] += math.radians(1.0)  # a transient, so the adaptive baseline cannot coast
    hold = np.zeros((1, 3))
    t0 = time.perf_counter()
    integrate(x0, hold, np.tile(tr.wind, (2, 1)), tr.params, DEFAULT_STEP, 1)
    compile_s = time.perf_counter() - t0
    n = int(round(duration / DEFAULT_STEP))
    wind = np.tile(tr.wind, (n, 1))
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        integrate(x0, hold, wind, tr.params, DEFAULT_STEP, 100)
        best = min(best, time.perf_counter() - t0)
    rk4_rate = duration / best

    u0 = np.zeros(3)

    def f(_t, x):
        return derivative(x, u0, tr.wind, tr.params)

    t0 = time.perf_counter()
    sol = solve_ivp(f, (0.0, baseline_duration), x0, method="RK45", rtol=1e-6)
    ivp_s = time.perf_counter() - t0
    ivp_rate = baseline_duration / ivp_s
    return {
        "step_s": DEFAULT_STEP,
        "rk4_sim_seconds": duration,
        "rk4_wall_seconds": best,
        "rk4_x_realtime": rk4_rate,
        "compile_seconds": compile_s,
        "solve_ivp_sim_seconds": baseline_duration,
        "solve_ivp_wall_seconds": ivp_s,
        "solve_ivp_evaluations": int(sol.nfev),
        "solve_ivp_x_realtime": ivp_rate,
        "speedup": rk4_rate / ivp_rate,
        "goal_x_realtime": 3000.0,
    }


def format_plant(r: dict) -> str:
    return "\n".join(
        [
            "Plant alone, one core (steady 8 m/s wind at 150 m, from trim with a 1 deg kick):",
            f"  compile (numba, once; cached on disk)   {r['compile_seconds']:8.2f} s",
            f"  RK4 at {r['step_s'] * 1e3:.0f} ms (compiled)     "
            f"{r['rk4_x_realtime']:10.0f} x real time "
            f"({r['rk4_sim_seconds']:.0f} s simulated in {r['rk4_wall_seconds']:.3f} s)",
            f"  solve_ivp RK45 rtol 1e-6 (baseline)   {r['solve_ivp_x_realtime']:10.1f} x real "
            f"time ({r['solve_ivp_sim_seconds']:.0f} s simulated, "
            f"{r['solve_ivp_evaluations']} evaluations)",
            f"  ratio                                  {r['speedup']:10.1f}",
            f"  goal                                   {r['goal_x_realtime']:10.0f} x real time",
        ]
    )


DEFAULT_SCENARIO = SCENARIO_DIR / "paper.toml"
LOOP_GOALS = {
    "inproc_x_realtime": 100.0,
    "hub_x_realtime": 5.0,
    "hub_floor_x_realtime": 3.0,
    "jitter_p99_us": 1000.0,
}
#: the hubs ``lta bench loop`` measures, in this order: the default first, then its baseline
BENCH_HUBS = ("lta", "remote")
#: the turbulence flight ``lta bench loop`` also times: the issue-15 envelope's kept
#: configuration (``tools.experiments.turbulence.KEPT_GAINS``, ``KEPT_LAYERS``) at its 25 m/s
#: edge, Dryden scale 1, seed 1, at the envelope's pitch; its baseline the same wind and seed
#: with the law alone
KEPT_FLIGHT = {"wind": 25.0, "scale": 1.0, "seed": 1, "pitch": KEPT_PITCH}


def scenario_of_length(src: Path, duration: float, out_dir: Path) -> Path:
    """A copy of scenario ``src`` whose ``[run] duration`` is ``duration`` s (the wind and
    the sensor draws of the first part are the original's)."""
    text = src.read_text()
    new, n = re.subn(
        r"(?m)^(\s*duration\s*=\s*)[0-9.eE+-]+", rf"\g<1>{duration:.1f}", text, count=1
    )
    if n != 1:
        raise ValueError(f"{src}: no [run] duration to change")
    path = out_dir / f"{src.stem}_{duration:g}s.toml"
    path.write_text(new)
    return path


def bench_loop(
    duration: float = 600.0,
    realtime_duration: float = 60.0,
    scenario: Path = DEFAULT_SCENARIO,
    out_dir: Path | None = None,
    repeats: int = 3,
) -> dict:
    """Lockstep speed in one process and over the hub, then real-time jitter and overruns.

    Parameters
    ----------
    duration : float
        Simulated seconds of each lockstep run (the scenario is extended to it).
    realtime_duration : float
        Length of the real-time run, s (wall = simulated).
    scenario : Path
        The scenario (default ``plant_sim/scenarios/paper.toml``).
    out_dir : Path, optional
        Where the runs write (default a temporary directory, removed afterwards).
    repeats : int
        How many times each in-process form is flown (interleaved); its figure is the
        fastest, with the median and the CPU time beside it.
    """
    if repeats < 1:
        raise ValueError(f"repeats: expected >= 1, got {repeats}")
    with contextlib.redirect_stdout(sys.stderr):  # the launcher's progress lines: not stdout
        return _bench_loop(duration, realtime_duration, scenario, out_dir, repeats)


def _bench_loop(duration, realtime_duration, scenario, out_dir, repeats) -> dict:
    from firmware.parameters import read_parm
    from plant_sim.scenario import load_scenario
    from tools.rig.closed_loop import run_in_process
    from tools.rig.hil import prepare_params

    tmp = None
    if out_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="lta-bench-loop-")
        out_dir = Path(tmp.name)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        base = load_scenario(scenario)
        sc_path = (
            scenario
            if duration <= base.duration
            else scenario_of_length(scenario, duration, out_dir)
        )
        sc = load_scenario(sc_path)
        gains, rig = prepare_params(sc, out_dir, None)
        values = {**read_parm(gains), **read_parm(rig)}
        # warm-up: numba's cache is loaded (or filled) outside the timed runs, for the
        # functions of the 1 Hz periods too (the slow frames, the schedule task)
        run_in_process(sc, values, None, duration=2.0)
        # Each of the three in-process forms flown ``repeats`` times, interleaved (a busy
        # neighbour then slows each form alike). Its speed is its fastest run, as timeit
        # and ``lta bench plant`` take it: a slower run is another process's time, not the
        # loop's; the median and the CPU time are reported beside it.
        # The baselines: the same loop over python-can's virtual bus (what the in-process
        # bus replaced), with the lean per-tick path of both sides all the same, and the
        # in-process bus carrying python-can's can.Message frames (its path before the
        # light frames, tools/rig/inproc_bus.Frame).
        forms = {
            "inproc": "inproc",
            "virtual": "inproc-virtual",
            "inproc-message": "inproc-message",
        }
        runs = {bus: [] for bus in forms}
        for _ in range(repeats):
            for bus, name in forms.items():
                c0 = time.process_time()
                res = run_in_process(sc, values, out_dir / name, duration=duration,
                                     bus=bus)  # fmt: skip
                cpu = time.process_time() - c0
                runs[bus].append({"wall_seconds": res["wall_seconds"], "cpu_seconds": cpu,
                                  "truth": _digest(out_dir / name / "truth.csv")})  # fmt: skip
        reference = runs["inproc"][0]["truth"]

        def best(bus):
            rs = runs[bus]
            walls = sorted(r["wall_seconds"] for r in rs)
            return {
                "wall_seconds": walls[0],
                "x_realtime": duration / walls[0],
                "x_realtime_runs": [duration / r["wall_seconds"] for r in rs],
                "x_realtime_median": duration / float(np.median(walls)),
                "cpu_x_realtime": duration / min(r["cpu_seconds"] for r in rs),
                "truth_identical": all(r["truth"] == reference for r in rs),
            }

        r, v, mm = best("inproc"), best("virtual"), best("inproc-message")
        inproc = {
            "sim_seconds": duration,
            "repeats": repeats,
            "wall_seconds": r["wall_seconds"],
            "x_realtime": r["x_realtime"],
            "x_realtime_runs": r["x_realtime_runs"],
            "x_realtime_median": r["x_realtime_median"],
            "cpu_x_realtime": r["cpu_x_realtime"],
            "repeats_truth_identical": r["truth_identical"],
            "virtual_bus_wall_seconds": v["wall_seconds"],
            "virtual_bus_x_realtime": v["x_realtime"],
            "virtual_bus_x_realtime_median": v["x_realtime_median"],
            "virtual_bus_truth_identical": v["truth_identical"],
            "message_frames_wall_seconds": mm["wall_seconds"],
            "message_frames_x_realtime": mm["x_realtime"],
            "message_frames_x_realtime_median": mm["x_realtime_median"],
            "message_frames_truth_identical": mm["truth_identical"],
        }
        inproc["layers"] = _layers_runs(out_dir / "layers", min(duration, 120.0))
        hubs = {kind: _hub_run(kind, sc_path, out_dir, duration, gains) for kind in BENCH_HUBS}
        for kind in BENCH_HUBS:
            truth = _digest(out_dir / f"hub-{kind}" / "truth.csv")
            hubs[kind]["truth_identical"] = truth == reference
        same = all(h["truth_identical"] for h in hubs.values())
        rt_len = max(realtime_duration, 60.0)
        rt_len = min(rt_len, sc.duration)
        realtime = _realtime_run(sc_path, out_dir / "realtime", rt_len, [gains])
        # the baseline: the loop's clock started at once, the plant process still starting
        at_once = out_dir / "boot_wait_0.parm"
        at_once.write_text("SCHED_BOOT_WAIT 0\n")
        realtime["started_at_once"] = _realtime_run(
            sc_path, out_dir / "realtime-at-once", rt_len, [gains, at_once]
        )
        # the baseline: the loop time-shared with the plant, as before SCHED_RT_PRIO
        shared = out_dir / "rt_prio_0.parm"
        shared.write_text("SCHED_RT_PRIO 0\n")
        realtime["time_shared"] = _realtime_run(
            sc_path, out_dir / "realtime-time-shared", rt_len, [gains, shared]
        )
        # the baseline: the idle CPUs left to halt between ticks, as before SCHED_CPU_LAT
        halting = out_dir / "cpu_lat_none.parm"
        halting.write_text("SCHED_CPU_LAT -1\n")
        realtime["cpu_halting"] = _realtime_run(
            sc_path, out_dir / "realtime-cpu-halting", rt_len, [gains, halting]
        )
        return {
            "scenario": str(scenario),
            "duration_s": duration,
            "inproc": inproc,
            "hub": hubs[BENCH_HUBS[0]],
            "hubs": hubs,
            "hub_speedup_over_baseline": hubs[BENCH_HUBS[0]]["x_realtime"]
            / hubs[BENCH_HUBS[1]]["x_realtime"],
            "lockstep_truth_identical": same,
            "realtime": realtime,
            "goals": LOOP_GOALS,
        }
    finally:
        if tmp is not None:
            tmp.cleanup()


def _digest(path: Path) -> str:
    """The SHA-256 of a file (a run's ``truth.csv``, compared byte for byte)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _layers_runs(out_dir: Path, seconds: float) -> dict:
    """The kept configuration's turbulence flight (``KEPT_FLIGHT``) in one process, ``seconds``
    long, as ``lta turbulence`` flies it (:func:`tools.experiments.turbulence.fly_one`):
    with its layers (``KEPT_LAYERS`` over ``KEPT_GAINS``) at their pitch and, the baseline,
    with the law alone at the turbulence sweep's default pitch (the law's own ceiling at
    25 m/s); x real time of each."""
    from tools.experiments.turbulence import SETPOINT, fly_one

    f = KEPT_FLIGHT
    runs = {}
    for name, layers, pitch in (("law_alone", (), SETPOINT[1]),
                                ("kept_layers", KEPT_LAYERS, f["pitch"])):  # fmt: skip
        row = fly_one(f["wind"], f["seed"], f["scale"], seconds / 60.0, out_dir / name,
                      str(KEPT_GAINS), [str(p) for p in layers], pitch=pitch)  # fmt: skip
        runs[name] = {"x_realtime": row["x_realtime"], "wall_seconds": seconds / row["x_realtime"]}
    return {**f, "law_pitch": SETPOINT[1], "sim_seconds": seconds,
            "gains": KEPT_GAINS.name, "layers": [p.name for p in KEPT_LAYERS], **runs}  # fmt: skip


def _realtime_run(sc_path: Path, out: Path, seconds: float, params: list[Path]) -> dict:
    """One real-time run over the relay hub (``lta hil --realtime``) and the firmware's
    scheduler report of it."""
    from tools.rig.hil import run_hil

    stolen_before = _stolen_seconds()
    run_hil(str(sc_path), out, realtime=True, duration=seconds, gains=params, trace=None)
    stolen_after = _stolen_seconds()
    sched = json.loads((out / "firmware_status.json").read_text())["scheduler"]
    jit = sched.get("jitter") or {}
    control = sched["tasks"]["control"]
    # which task overran, and whether on its own time (CPU) or another process's (wall)
    by_task = {
        name: {k: t.get(k) for k in ("overruns", "max_us", "cpu_max_us", "budget_us")}
        for name, t in sched["tasks"].items()
        if t["overruns"]
    }
    return {
        "policy": sched.get("policy"),
        "cpu_latency": sched.get("cpu_latency"),
        # the time the host ran something else on this machine's CPUs meanwhile
        "stolen_ms": None
        if stolen_before is None or stolen_after is None
        else 1000.0 * (stolen_after - stolen_before),
        "overruns_by_task": by_task,
        "seconds": seconds,
        "ticks": sched["ticks"],
        "period_us": sched["period_us"],
        "jitter_median_us": jit.get("period_dev_median_us", math.nan),
        "jitter_p99_us": jit.get("period_dev_p99_us", math.nan),
        "jitter_max_us": jit.get("period_dev_max_us", math.nan),
        "late_median_us": jit.get("late_median_us", math.nan),
        "late_p99_us": jit.get("late_p99_us", math.nan),
        "late_max_us": jit.get("late_max_us", math.nan),
        "missed_deadlines": sched["missed_deadlines"],
        "loop_overruns": sched["loop_overruns"],
        "task_overruns": sum(t["overruns"] for t in sched["tasks"].values()),
        "task_slips": sum(t["slips"] for t in sched["tasks"].values()),
        "control_max_us": control["max_us"],
        "control_max_at_s": control.get("max_at_s"),
        "control_cpu_max_us": control.get("cpu_max_us"),
        "control_avg_us": control["avg_us"],
        "gc_max_us": sched["tasks"].get("gc", {}).get("max_us"),
        "gc_avg_us": sched["tasks"].get("gc", {}).get("avg_us"),
        "control_budget_us": control["budget_us"],
        "load": sched["load"],
    }


def _stolen_seconds() -> float | None:
    """CPU seconds the hypervisor took from this (virtual) machine since boot, all CPUs
    (``/proc/stat``'s steal column; None where there is none)."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def _cpu_seconds(pid: int) -> float | None:
    """CPU seconds (user + system) of a running process, from /proc (None elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _hub_run(kind: str, sc_path: Path, out_dir: Path, duration: float, gains: Path) -> dict:
    """One lockstep ``lta hil`` run (with its trace) over a hub of ``kind`` started here."""
    import resource

    from tools.rig.can_hub import start_hub
    from tools.rig.hil import run_hil

    def cpu(who):
        u = resource.getrusage(who)
        return u.ru_utime + u.ru_stime

    children0, self0 = cpu(resource.RUSAGE_CHILDREN), cpu(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    with start_hub(kind=kind) as hub:
        m = run_hil(
            str(sc_path), out_dir / f"hub-{kind}", duration=duration, gains=str(gains),
            can_spec=hub.spec,
        )  # fmt: skip
        wall = time.perf_counter() - t0  # with the start of the processes
        hub_cpu = _cpu_seconds(hub.proc.pid)
        # the firmware and the plant are reaped children by now; the hub is not yet
        processes_cpu = cpu(resource.RUSAGE_CHILDREN) - children0
    sim = m["plant"]["sim_seconds"]
    return {
        "hub": kind,
        "transport": m["transport"],
        "sim_seconds": sim,
        "wall_seconds": wall,
        "loop_x_realtime": m["plant"]["x_realtime"],  # the plant's loop alone
        "x_realtime": duration / wall,
        "sync_resends": m["plant"]["sync_resends"],
        "trace": True,
        "cpu_s_per_sim_s": {
            "hub": None if hub_cpu is None else hub_cpu / sim,
            "firmware_and_plant": processes_cpu / sim,  # their start included
            "launcher": (cpu(resource.RUSAGE_SELF) - self0) / sim,  # the trace recorder
        },
    }


def format_loop(r: dict) -> str:
    ip, rt, g = r["inproc"], r["realtime"], r["goals"]
    overruns = rt["loop_overruns"] + rt["task_overruns"]

    def ok(flag: bool) -> str:
        return "met" if flag else "NOT met"

    def cpu(x) -> str:
        return "   -" if x is None else f"{x:6.3f}"

    label = {"lta": "over the relay hub (default)", "remote": "over python-can-remote (baseline)"}
    lines = [
        f"Closed loop, {r['scenario']} for {r['duration_s']:.0f} s simulated, lockstep:",
        f"  {'':50s} {'x real time':>11s} {'wall s':>8s}   goal",
        f"  {'one process (in-process bus)':50s} {ip['x_realtime']:11.1f} "
        f"{ip['wall_seconds']:8.1f}   {g['inproc_x_realtime']:.0f} x: "
        f"{ok(ip['x_realtime'] >= g['inproc_x_realtime'])}",
    ]
    if "x_realtime_runs" in ip:
        each = " / ".join(f"{x:.1f}" for x in ip["x_realtime_runs"])
        lines.append(
            f"    fastest of {ip['repeats']} runs, interleaved with the baselines' (each: "
            f"{each}; median {ip['x_realtime_median']:.1f}; on CPU time "
            f"{ip['cpu_x_realtime']:.1f}); truth.csv the same in every run: "
            f"{'yes' if ip['repeats_truth_identical'] else 'NO'}"
        )
    if "virtual_bus_x_realtime" in ip:
        lines.append(
            f"  {'one process over python-can virtual (baseline)':50s} "
            f"{ip['virtual_bus_x_realtime']:11.1f} {ip['virtual_bus_wall_seconds']:8.1f}   "
            f"truth.csv identical: {'yes' if ip['virtual_bus_truth_identical'] else 'NO'}"
        )
    if "message_frames_x_realtime" in ip:
        lines.append(
            f"  {'one process, in-process bus, can.Message frames':50s} "
            f"{ip['message_frames_x_realtime']:11.1f} {ip['message_frames_wall_seconds']:8.1f}   "
            f"truth.csv identical: {'yes' if ip['message_frames_truth_identical'] else 'NO'}"
        )
    if (lay := ip.get("layers")) is not None:
        lines.append(
            f"  one process, {lay['wind']:g} m/s Dryden scale {lay['scale']:g} seed "
            f"{lay['seed']}, {lay['sim_seconds']:.0f} s (the turbulence envelope's flight, "
            f"{lay['pitch']:g} deg; the law alone at {lay['law_pitch']:g} deg, its ceiling):"
        )
        gains = lay.get("gains", "the gains")
        for key, label_ in (("kept_layers", f"{gains} with the kept layers"),
                            ("law_alone", f"{gains} alone (baseline)")):  # fmt: skip
            lines.append(
                f"    {label_:48s} {lay[key]['x_realtime']:11.1f} {lay[key]['wall_seconds']:8.1f}"
            )
    for kind, h in r["hubs"].items():
        goal = (
            f"   {g['hub_x_realtime']:.0f} x: {ok(h['x_realtime'] >= g['hub_x_realtime'])} "
            f"(floor {g['hub_floor_x_realtime']:.0f} x: "
            f"{ok(h['x_realtime'] >= g['hub_floor_x_realtime'])})"
            if kind == BENCH_HUBS[0]
            else ""
        )
        lines.append(
            f"  {'two processes ' + label.get(kind, kind):50s} {h['x_realtime']:11.1f} "
            f"{h['wall_seconds']:8.1f}{goal}"
        )
    lines.append(
        f"  relay / python-can-remote: {r['hub_speedup_over_baseline']:.2f} x "
        "(same run, one after the other)"
    )
    lines.append(
        f"  {'CPU s per simulated s:':26s} {'hub':>6s}   {'firmware+plant':>14s}   "
        f"{'launcher (trace)':>16s}"
    )
    for kind, h in r["hubs"].items():
        c = h["cpu_s_per_sim_s"]
        lines.append(
            f"    {kind:24s} {cpu(c['hub'])}   {cpu(c['firmware_and_plant']):>14s}   "
            f"{cpu(c['launcher']):>16s}"
        )
    return "\n".join(
        lines
        + [
            "  truth.csv identical to the one process's over every hub: "
            f"{'yes' if r['lockstep_truth_identical'] else 'NO'}",
            f"Real time ({rt['seconds']:.0f} s, {rt['ticks']} ticks of "
            f"{rt['period_us'] / 1000:.0f} ms, over the relay hub):",
            f"  loop period jitter  median {rt['jitter_median_us']:8.1f} us   p99 "
            f"{rt['jitter_p99_us']:8.1f} us   max {rt['jitter_max_us']:8.1f} us   "
            f"(goal p99 < {g['jitter_p99_us']:.0f} us: "
            f"{ok(rt['jitter_p99_us'] < g['jitter_p99_us'])})",
            f"  start lateness      median {rt['late_median_us']:8.1f} us   p99 "
            f"{rt['late_p99_us']:8.1f} us   max {rt['late_max_us']:8.1f} us",
            f"  loop under {rt.get('policy') or 'an unrecorded policy'}, "
            f"{rt.get('cpu_latency') or 'an unrecorded cpu latency request'}" + _stolen_text(rt),
            f"  overruns {overruns} (loop {rt['loop_overruns']}, tasks {rt['task_overruns']}), "
            f"missed deadlines {rt['missed_deadlines']}, slips {rt['task_slips']} "
            f"(goal: no overruns: {ok(overruns == 0)})",
            *_overrun_lines(rt, "    "),
            f"  control task avg {rt['control_avg_us']:.0f} us, max {rt['control_max_us']:.0f} "
            f"us of a {rt['control_budget_us']} us budget"
            + (
                f" (at {rt['control_max_at_s']:.2f} s)"
                if rt.get("control_max_at_s") is not None
                else ""
            )
            + f" (goal: inside it: {ok(rt['control_max_us'] <= rt['control_budget_us'])}); "
            f"load {100 * rt['load']:.1f} %",
        ]
        + (
            [
                f"  control task max in CPU time (preemption by other processes left out) "
                f"{rt['control_cpu_max_us']:.0f} us"
            ]
            if rt.get("control_cpu_max_us") is not None
            else []
        )
        + _baseline_lines(
            rt.get("time_shared"), "the same, the loop time-shared (SCHED_RT_PRIO 0, the baseline):"
        )
        + _baseline_lines(
            rt.get("cpu_halting"),
            "the same, the idle CPUs left to halt (SCHED_CPU_LAT -1, the baseline):",
        )
        + _baseline_lines(
            rt.get("started_at_once"),
            "the same, the loop's clock started at once (SCHED_BOOT_WAIT 0, the baseline):",
        )  # fmt: skip
        + (
            [
                f"  garbage collection (the 'gc' task, 1 Hz) avg {rt['gc_avg_us']:.0f} us, "
                f"max {rt['gc_max_us']:.0f} us"
            ]
            if rt.get("gc_max_us") is not None
            else []
        )
    )


def _overrun_lines(rt: dict, indent: str) -> list[str]:
    """One line for each task that overran: its longest run in wall and in CPU time (a
    wall time over the budget for a CPU time inside it is another process's time)."""
    return [
        f"{indent}{name}: {t['overruns']} over its {t['budget_us']} us, longest "
        f"{t['max_us']:.0f} us"
        + (f" ({t['cpu_max_us']:.0f} us of CPU)" if t.get("cpu_max_us") is not None else "")
        for name, t in (rt.get("overruns_by_task") or {}).items()
    ]


def _stolen_text(rt: dict) -> str:
    """``"; the host took N ms of CPU meanwhile"`` where the machine counts it."""
    ms = rt.get("stolen_ms")
    return "" if ms is None else f"; the host took {ms:.0f} ms of the CPUs meanwhile"


def _baseline_lines(b: dict | None, title: str) -> list[str]:
    """A real-time baseline's summary lines (none when it was not run)."""
    if b is None:
        return []
    line = (
        f"    overruns {b['loop_overruns'] + b['task_overruns']}, control task max "
        f"{b['control_max_us']:.0f} us"
    )
    if b.get("control_max_at_s") is not None:
        line += f" at {b['control_max_at_s']:.2f} s"
    if b.get("control_cpu_max_us") is not None:
        line += f", {b['control_cpu_max_us']:.0f} us in CPU time"
    line += f"; jitter p99 {b['jitter_p99_us']:.1f} us, max {b['jitter_max_us']:.0f} us"
    line += _stolen_text(b)
    return [f"  {title}", line, *_overrun_lines(b, "      ")]


EXAMPLE_CAMPAIGN = Path(__file__).resolve().parent / "campaigns" / "example.toml"


def bench_campaign(runs: int = 8, duration: float = 30.0, campaign: Path = EXAMPLE_CAMPAIGN):
    """Campaign throughput: the same small campaign
    (``tools/experiments/campaigns/example.toml`` cut to
    ``runs`` runs of ``duration`` s, without its gusts, steps and faults) run one after
    the other in this process (the baseline, no Dask), then on a LocalCluster of 1 and of 2
    worker processes, in the same invocation. Runs per second exclude the cluster's start
    and the per-worker warm-up (both reported); the three tables must be identical."""
    with contextlib.redirect_stdout(sys.stderr):
        return _bench_campaign(runs, duration, campaign)


def _bench_campaign(runs, duration, campaign_path) -> dict:
    import tomllib

    from tools.experiments.campaign import (
        WALL_COLUMN,
        format_cell,
        load_table,
        parse_campaign,
        prepare_out,
        run_campaign,
        run_one,
        table_columns,
        warm_up,
    )

    data = tomllib.loads(Path(campaign_path).read_text())
    data["campaign"]["duration"] = duration
    data["wind"].pop("gusts", None)
    data["wind"].pop("steps", None)
    data.pop("faults", None)
    last_sp = max((s["time"] for s in data.get("setpoints", [])), default=0.0)
    data.setdefault("success", {})["evaluate_after"] = max(0.0, (duration - last_sp) / 2)
    camp = parse_campaign(data, str(campaign_path))
    cols = [c for c in table_columns(camp) if c != WALL_COLUMN]
    with tempfile.TemporaryDirectory(prefix="lta-bench-campaign-") as tmp:
        tmp = Path(tmp)
        gains = prepare_out(camp, tmp / "serial")
        warm_up(gains)
        t0 = time.perf_counter()
        serial_rows = [run_one(camp, i, gains)["row"] for i in range(runs)]
        serial_wall = time.perf_counter() - t0
        serial_table = [[format_cell(r[c]) for c in cols] for r in serial_rows]
        out = {
            "campaign": str(campaign_path),
            "runs": runs,
            "sim_seconds_per_run": duration,
            "serial": {
                "wall_seconds": serial_wall,
                "runs_per_second": runs / serial_wall,
                "sim_x_realtime": runs * duration / serial_wall,
            },
        }
        same = True
        for k in (1, 2):
            d = tmp / f"workers{k}"
            d.mkdir()
            (d / "gains.parm").write_text((tmp / "serial" / "gains.parm").read_text())
            s = run_campaign(camp, d, runs=runs, workers=k, report=False, progress=lambda *_: None)
            _, rows = load_table(d)
            same &= [[r[c] for c in cols] for r in rows] == serial_table
            w = s["run_wall_seconds"]
            out[f"workers_{k}"] = {
                "workers": s["workers"],
                "startup_seconds": s["startup_seconds"],
                "warm_up_seconds": s["warm_up_seconds"],
                "wall_seconds": w,
                "runs_per_second": runs / w,
                "sim_x_realtime_per_worker": runs * duration / w / k,
            }
        out["speedup_2_over_1"] = (
            out["workers_2"]["runs_per_second"] / out["workers_1"]["runs_per_second"]
        )
        out["efficiency_2"] = out["speedup_2_over_1"] / 2.0
        out["tables_identical"] = bool(same)
        out["cpu_count"] = os.cpu_count()
        return out


def format_campaign(r: dict) -> str:
    s, w1, w2 = r["serial"], r["workers_1"], r["workers_2"]
    return "\n".join(
        [
            f"Campaign throughput, {r['campaign']}: {r['runs']} runs of "
            f"{r['sim_seconds_per_run']:.0f} s simulated ({r['cpu_count']} cores):",
            f"  {'':38s} {'runs/s':>8s} {'sim s / wall s':>15s} {'wall s':>8s}",
            f"  {'one process, no Dask (baseline)':38s} {s['runs_per_second']:8.3f} "
            f"{s['sim_x_realtime']:15.1f} {s['wall_seconds']:8.1f}",
            f"  {'Dask LocalCluster, 1 worker':38s} {w1['runs_per_second']:8.3f} "
            f"{w1['sim_x_realtime_per_worker']:15.1f} {w1['wall_seconds']:8.1f}   (per worker)",
            f"  {'Dask LocalCluster, 2 workers':38s} {w2['runs_per_second']:8.3f} "
            f"{w2['sim_x_realtime_per_worker']:15.1f} {w2['wall_seconds']:8.1f}   (per worker)",
            f"  speed-up 2 workers / 1 worker: {r['speedup_2_over_1']:.2f} x "
            f"(efficiency {100 * r['efficiency_2']:.0f} %)",
            f"  cluster start + warm-up (not in the rates): 1 worker "
            f"{w1['startup_seconds']:.1f} s, 2 workers {w2['startup_seconds']:.1f} s",
            f"  tables identical (baseline, 1 and 2 workers): "
            f"{'yes' if r['tables_identical'] else 'NO'}",
        ]
    )


def _handler(args) -> int:
    if args.what == "plant":
        r = bench_plant(duration=args.duration or 300.0)
        print(json.dumps(r, indent=2) if args.json else format_plant(r))
        return 0
    if args.what == "loop":
        r = bench_loop(duration=args.duration or 600.0, realtime_duration=args.realtime_duration,
                       repeats=args.repeats)  # fmt: skip
        print(json.dumps(r, indent=2) if args.json else format_loop(r))
        return 0
    if args.what == "campaign":
        r = bench_campaign(runs=args.runs, duration=args.duration or 30.0)
        print(json.dumps(r, indent=2) if args.json else format_campaign(r))
        return 0
    raise SystemExit(f"lta bench: unknown benchmark {args.what!r}")


def add_parser(subparsers):
    p = subparsers.add_parser("bench", help="speed benchmarks (figures with their baselines)")
    p.add_argument("what", choices=["plant", "loop", "campaign"], help="what to measure")
    p.add_argument(
        "--duration",
        type=positive_float,
        default=None,
        help="simulated s (default: plant 300, loop 600, campaign 30 per run)",
    )
    p.add_argument(
        "--runs", type=positive_int, default=8, help="campaign: number of runs (default 8)"
    )
    p.add_argument(
        "--realtime-duration",
        type=positive_float,
        default=60.0,
        help="loop: length of the real-time run, s (at least 60)",
    )
    p.add_argument(
        "--repeats",
        type=positive_int,
        default=3,
        help="loop: runs of each in-process form, interleaved; the fastest is its figure "
        "(default 3)",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_handler)
