"""``lta soak``: the long rehearsals.

``lta soak --hours 6 --out DIR`` (lockstep, one process): hours of turbulent wind whose
mean wanders over the 4-25 m/s envelope, a random fault of the failsafe table every few
minutes, an operator (a MAVLink ground station in the run's time) sending heartbeats every
second and a new set-point every few minutes. Everything is drawn from ``--seed``: the
same seed, the same run. It reports every fault injected, whether the failsafe the table
expects fired and recovered, the failsafes that fired with no fault, and the logs
(``truth.csv`` and ``firmware_log.csv`` at ``--log-rate``, ``events.json``, ``soak.json``).

``lta soak --realtime --minutes 10 --out DIR``: the firmware and plant processes over the
CAN hub, paced by the wall clock, while another process floods the firmware's MAVLink port
with valid and malformed packets; it reports the loop's overruns, missed deadlines and
jitter (``soak.json``).
"""

from __future__ import annotations

import copy
import json
import math
import socket
import sys
import time
from pathlib import Path

import numpy as np

from firmware.failsafe import rule_table
from plant_sim.scenario import load_scenario, write_scenario
from tools.cli_args import PARAMS_HELP, checked_param_files
from tools.experiments.fault_table import BASE, FAULT_START, FAULT_TABLE
from tools.experiments.run_metrics import SLACK_TENSION_N, read_truth
from tools.json_out import json_ready
from tools.rig.closed_loop import run_in_process

WIND_STEP_S = 120.0  # s between changes of the mean wind
FAULT_EVERY_S = 300.0  # s: one fault per slot, at a random time inside it
COMMAND_EVERY_S = 180.0  # s between operator set-points
RECOVERY_ROOM_S = 30.0  # s of flight a fault must leave after its end (to see it recover)
ENVELOPE = (4.0, 25.0)  # m/s
# Dryden scale of the soak: 0.5, the fault table's. There (``lta turbulence --scale 0.5``)
# no tether goes slack at any mean wind of 4-25 m/s; at 1.0 one is slack 4-8 % of the time
# at 8-15 m/s and the shroud rolls over at 17.5-25 m/s, gusts the winches' 1 m/s cannot
# answer: turbulence at full scale is work for the controller, not for the failsafes.
TURBULENCE = 0.5
# Every case that needs no parameter of its own (the storm is too long for a slot).
SOAK_CASES = tuple(c for c in FAULT_TABLE if c.name != "wind_over_envelope" and not c.extra)
SOAK_INITIAL = {"altitude": 150.0, "pitch": 5.0, "roll": 0.0}  # trim and first target
TENSION_RULES = ("slack", "overload")  # of the turbulence as much as of any fault
# The wind walk reaches the envelope's top (25 m/s at the reference height) on purpose;
# there the gusts at the shroud take the anemometer's 5 s mean over FS_WIND_MAX (27 m/s)
# and the descent is the right answer to the weather, not a false alarm. It counts as
# explained only when the mean wind was that high (the truth's, within WEATHER_MARGIN).
WIND_RULE = "wind beyond envelope"
WEATHER_MARGIN = 1.0  # m/s below ENVELOPE's top


def soak_plan(hours: float, seed: int, scale: float = TURBULENCE,
              vehicle: str | None = None) -> dict:  # fmt: skip
    """The scenario (as a TOML dictionary), the operator's commands and the faults;
    ``scale`` the Dryden scale (the same wind, faults and commands at any scale);
    ``vehicle`` a vehicle file, made absolute (None: the default vehicle; the same wind,
    faults and commands for any vehicle)."""
    rng = np.random.default_rng([seed, 0x50A4])
    duration = hours * 3600.0
    mean0 = 10.0
    steps, mean = [], mean0
    for k in range(1, int(duration // WIND_STEP_S)):
        new = float(np.clip(mean + rng.normal(0.0, 2.0), *ENVELOPE))
        steps.append({"time": k * WIND_STEP_S, "delta": round(new - mean, 3)})
        mean = mean + round(new - mean, 3)
    faults = []
    for k in range(int(duration // FAULT_EVERY_S)):
        case = SOAK_CASES[int(rng.integers(len(SOAK_CASES)))]
        slot = k * FAULT_EVERY_S
        room = FAULT_EVERY_S - case.duration - 60.0
        start = round(slot + 30.0 + float(rng.uniform(0.0, max(0.0, room - 30.0))), 2)
        if start + case.duration + RECOVERY_ROOM_S > duration:
            break
        faults.append({"case": case.name, **case.fault, "start": start, "duration": case.duration})
    commands = []
    for k in range(1, int(duration // COMMAND_EVERY_S)):
        commands.append(
            {
                "time": k * COMMAND_EVERY_S,
                "altitude": round(float(rng.uniform(130.0, 170.0)), 1),
                "pitch": round(float(rng.uniform(3.0, 10.0)), 1),
            }
        )
    commands = sorted(commands + _case_setpoints(faults, commands), key=lambda c: c["time"])
    scenario = {
        "run": {"duration": duration, "seed": int(seed), "control_rate": 100.0},
        "vehicle": {"file": str(Path(vehicle).resolve()) if vehicle else ""},
        "initial": dict(SOAK_INITIAL),
        "wind": {
            "mean_speed": mean0,
            "reference_height": 150.0,
            "turbulence_scale": float(scale),
            "steps": steps,
        },
        "sensors": {"noise": True},
        "faults": [{k: v for k, v in f.items() if k != "case"} for f in faults],
    }
    return {"scenario": scenario, "faults": faults, "commands": commands}


def plan_until(plan: dict, stop_at: float) -> dict:
    """The first ``stop_at`` s of a soak plan: the same wind, faults and commands (a
    plan's draws depend on its hours, so a shorter plan is not its beginning), cut there.
    A fault without :data:`RECOVERY_ROOM_S` of flight after its end is left out, as
    :func:`soak_plan` leaves it out at the plan's end (its case's set-points, if any, stay
    with the commands). For replaying the start of a long soak with other layers."""
    sc = copy.deepcopy(plan["scenario"])
    sc["run"]["duration"] = float(stop_at)
    sc["wind"]["steps"] = [w for w in sc["wind"]["steps"] if w["time"] < stop_at]
    faults = [f for f in plan["faults"]
              if f["start"] + f["duration"] + RECOVERY_ROOM_S <= stop_at]  # fmt: skip
    sc["faults"] = [{k: v for k, v in f.items() if k != "case"} for f in faults]
    commands = [c for c in plan["commands"] if c["time"] < stop_at]
    return {"scenario": sc, "faults": faults, "commands": commands}


def _case_setpoints(faults: list[dict], commands: list[dict]) -> list[dict]:
    """The operator's part of a case flown as the fault table flies it: a case with
    set-points (the drive stall, during a 5 m climb) gets them as commands at its start,
    relative to the table's trim (150 m) and to the soak's target then in force. A stalled drive
    that is commanded to stand still cannot be told from a working one: without the climb
    its detection time is the noise's, not the rule's."""
    by_case = {c.name: c for c in FAULT_TABLE}
    base_alt = BASE["initial"]["altitude"]
    out = []
    for f in faults:
        for sp in by_case[f["case"]].setpoints:
            t = round(f["start"] + sp["time"] - FAULT_START, 2)
            before = [c for c in commands if c["time"] <= t]
            last = before[-1] if before else SOAK_INITIAL
            alt, pitch = last["altitude"], last["pitch"]
            out.append(
                {"time": t, "altitude": round(alt + sp["altitude"] - base_alt, 1), "pitch": pitch}
            )
    return out


class Operator:
    """A ground station in the run's time: HEARTBEAT every simulated second, the planned
    set-points as MAVLink commands, every COMMAND_ACK counted."""

    def __init__(self, commands: list[dict]):
        from groundstation.vehicle import mavlink

        self.ml = mavlink
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, 255, 190)
        self.parser = mavlink.MAVLink(None, 255, 190)
        self.heartbeat = bytes(self.mav.heartbeat_encode(6, 8, 0, 0, 4).pack(self.mav))
        self.commands = list(commands)
        self.link = None
        self.sent = 0
        self.acks: dict[str, int] = {}
        self.statustexts = 0

    def attach(self, fc):
        from firmware.mavlink.link import MavlinkLink

        self.link = MavlinkLink(fc, f"udpout:127.0.0.1:{self.port}")

    def _send(self, msg) -> None:
        self.sock.sendto(bytes(msg.pack(self.mav)), ("127.0.0.1", self.link.local_address[1]))

    def on_period(self, k: int, _bus) -> None:
        if self.link is None:
            return
        t = k * 0.01
        if k % 100 == 0:
            self.sock.sendto(self.heartbeat, ("127.0.0.1", self.link.local_address[1]))
        while self.commands and self.commands[0]["time"] <= t + 1e-9:
            c = self.commands.pop(0)
            ml = self.ml
            self._send(
                self.mav.command_long_encode(
                    1, 1, ml.MAV_CMD_USER_1, 0, c["pitch"], 0.0, c["altitude"], 0, 0, 0, 0
                )
            )
            self.sent += 1
        while True:
            try:
                data = self.sock.recv(65536)
            except OSError:
                break
            try:
                msgs = self.parser.parse_buffer(data) or []
            except Exception:
                msgs = []
            for m in msgs:
                kind = m.get_type()
                if kind == "COMMAND_ACK":
                    name = self.ml.enums["MAV_RESULT"][m.result].name
                    self.acks[name] = self.acks.get(name, 0) + 1
                elif kind == "STATUSTEXT":
                    self.statustexts += 1

    def close(self) -> None:
        if self.link is not None:
            self.link.close()
        self.sock.close()


def check_faults(faults: list[dict], history: dict, duration: float) -> list[dict]:
    """For every injected fault: did an expected rule fire within the stated time (plus a
    period of margin), and did everything that fired for it recover before the next one."""
    by_case = {c.name: c for c in FAULT_TABLE}
    firings = sorted((det, rec, name) for name, hist in history.items() for det, rec, _ in hist)
    out = []
    for i, f in enumerate(faults):
        case = by_case[f["case"]]
        t0, t1 = f["start"], f["start"] + f["duration"]
        t_next = faults[i + 1]["start"] if i + 1 < len(faults) else duration
        mine = [x for x in firings if t0 <= x[0] < t_next]
        hit = next((x for x in mine if x[2] in case.expect + case.also), None)
        row = {
            "case": case.name,
            "start": t0,
            "end": t1,
            "expected": list(case.expect + case.also),
            "fired": sorted({x[2] for x in mine}),
            "detected_after_s": None if hit is None else round(hit[0] - t0, 3),
            "recovered_after_s": None if hit is None or hit[1] is None else round(hit[1] - t1, 3),
        }
        # A case that shows only while the winches move (the stall: its table climb) is
        # detected as fast as the motion builds up, which the wind sets: the table's stated
        # time holds for its 8 m/s climb, the soak bounds it by the fault's duration.
        within = case.duration if case.setpoints else case.within_s
        if case.expect:
            ok = (
                hit is not None
                and hit[0] - t0 <= within + 0.05
                and hit[1] is not None
                and hit[1] < t_next
            )
        else:  # tolerated: nothing but the advisories and the tension rules may fire
            ok = all(rule_table().get(x[2]) == "warn" or _tension_rule(x[2]) for x in mine)
        row["ok"] = bool(ok)
        out.append(row)
    return out


def unexplained_failsafes(history: dict, faults: list[dict], truth: dict):
    """([(rule, detected s)], [weather descents' detected s]): the failsafes no fault
    explains, and the wind rule's descents that the weather does. A failsafe belongs to a
    fault from the fault's start to a minute after its end; the tension rules belong to
    the turbulence as much as to any fault; the wind rule belongs to the weather when the
    mean wind was within WEATHER_MARGIN of the envelope's top."""
    windows = [(f["start"], f["start"] + f["duration"] + 60.0) for f in faults]
    weather = [
        det for det, _, _ in history.get(WIND_RULE, [])
        if _mean_wind_at(truth, det) >= ENVELOPE[1] - WEATHER_MARGIN
    ]  # fmt: skip
    unexplained = [
        (name, det) for name, hist in history.items() for det, _, _ in hist
        if not any(a <= det < b for a, b in windows) and not _tension_rule(name)
        and not (name == WIND_RULE and det in weather)
    ]  # fmt: skip
    return unexplained, weather


def _mean_wind_at(truth: dict, t: float) -> float:
    """The scenario's mean wind (m/s, at the reference height) in force at time ``t``."""
    i = int(np.searchsorted(truth["t_s"], t, side="right")) - 1
    return float(truth["wind_mean_ref"][max(i, 0)])


def _tension_rule(name: str) -> bool:
    return name.startswith("tether ") and name.endswith(TENSION_RULES)


def run_lockstep_soak(
    hours: float, seed: int, out_dir: Path, *, gains: str | None = None, log_rate: float = 10.0,
    progress=None, layers=(), scale: float = TURBULENCE, vehicle: str | None = None,
    stop_at: float | None = None,
) -> dict:  # fmt: skip
    """The lockstep soak; ``layers`` (``--params`` files) over the gains and the rig
    calibration, in order (a later value wins); ``scale`` the Dryden scale; ``vehicle`` a
    vehicle file (None: the default vehicle; the gains or layers must be made for it);
    ``stop_at`` (s) flies only the start of the ``hours`` plan (:func:`plan_until`)."""
    from firmware.parameters import read_layers, read_parm
    from tools.rig.hil import prepare_params

    out_dir.mkdir(parents=True, exist_ok=True)
    plan = soak_plan(hours, seed, scale, vehicle)
    if stop_at is not None:
        plan = plan_until(plan, stop_at)
    path = out_dir / "scenario.toml"
    write_scenario(path, plan["scenario"])
    (out_dir / "plan.json").write_text(json.dumps(plan, indent=1))
    sc = load_scenario(path)
    g, rig = prepare_params(sc, out_dir, gains)
    values = {**read_parm(g), **read_parm(rig), **read_layers(list(layers), require=False)}
    op = Operator(plan["commands"])
    t0 = time.perf_counter()
    error = None
    result = None
    try:
        result = run_in_process(
            sc, values, out_dir, on_period=op.on_period, attach=op.attach, progress=progress,
            log_rate=log_rate, tap_bus=False,
        )  # fmt: skip
    except Exception as exc:  # a soak reports the crash, with its text, rather than dying
        error = f"{type(exc).__name__}: {exc}"
    finally:
        op.close()
    wall = time.perf_counter() - t0
    flown_h = sc.duration / 3600.0
    summary = {
        "hours": flown_h,
        "plan_hours": hours,
        "seed": seed,
        "turbulence_scale": float(scale),
        "vehicle": sc.vehicle_file or "default",
        # the schedule flown: a soak's verdict is the schedule's as much as the layers'
        "gains": str(gains) if gains else "designed",
        "params": [str(p) for p in layers],
        "wall_seconds": wall,
        "x_realtime": flown_h * 3600.0 / wall if wall > 0 else math.inf,
        "error": error,
        "commands_sent": op.sent,
        "command_acks": op.acks,
        "statustexts_received": op.statustexts,
    }
    if result is not None:
        fw = result["firmware"]
        fs = fw["failsafes"]
        rows = check_faults(plan["faults"], fs["history"], sc.duration)
        truth = read_truth(out_dir / "truth.csv")
        unexplained, weather = unexplained_failsafes(fs["history"], plan["faults"], truth)
        tension_events = sum(len(h) for n, h in fs["history"].items() if _tension_rule(n))
        t_min = np.min([truth[k] for k in truth if k.startswith("tension_")], axis=0)
        summary.update(
            faults_injected=len(rows),
            faults_ok=sum(r["ok"] for r in rows),
            faults=rows,
            unexplained_failsafes=unexplained,
            active_at_end=[n for n in fs["active"] if not _tension_rule(n)],
            tension_failsafes=tension_events,
            weather_descents=weather,
            slack_time_fraction=float(np.mean(t_min < SLACK_TENSION_N)),
            altitude_range_m=[float(-truth["z"].max()), float(-truth["z"].min())],
            events=len(fw["events"]),
            scheduler={k: fw["scheduler"][k] for k in ("ticks", "loop_overruns")},
            sync_gaps=fw["sync_gaps"],
            plant=result["plant"].get("faults_injected", {}),
        )
        (out_dir / "events.json").write_text(json.dumps(json_ready(fw["events"])))
    (out_dir / "soak.json").write_text(json.dumps(json_ready(summary), indent=1))
    return summary


def soak_failures(s: dict) -> list[str]:
    """Why a lockstep soak fails (empty: it passed): an exception, a fault not detected or
    not recovered, a failsafe with no fault, one still active at the end, or a flight that
    left the air (the plant has no ground: an altitude below 0 m is a crash)."""
    why = []
    if s["error"] is not None:
        why.append(f"error: {s['error']}")
    if "faults" not in s:
        return why
    if s["faults_ok"] != s["faults_injected"]:
        why.append(f"{s['faults_injected'] - s['faults_ok']} faults not detected and recovered")
    if s["unexplained_failsafes"]:
        why.append(f"{len(s['unexplained_failsafes'])} failsafes with no fault")
    if s["active_at_end"]:
        why.append(f"failsafes active at the end: {', '.join(s['active_at_end'])}")
    if s["altitude_range_m"][0] <= 0.0:
        why.append(
            f"the shroud reached the ground (lowest altitude {s['altitude_range_m'][0]:.1f} m)"
        )
    return why


def format_soak(s: dict) -> str:
    lines = [
        f"lockstep soak: {s['hours']:g} h simulated"
        + (
            f" (the first of a {s['plan_hours']:g} h plan)"
            if s.get("plan_hours", s["hours"]) != s["hours"]
            else ""
        )
        + f" in {s['wall_seconds']:.0f} s "
        f"({s['x_realtime']:.1f}x real time), seed {s['seed']}, Dryden scale "
        f"{s.get('turbulence_scale', TURBULENCE):g}"
        + (f", --gains {s['gains']}" if s.get("gains", "designed") != "designed" else "")
        + (f", --params {' '.join(s['params'])}" if s.get("params") else ""),
        f"  error: {s['error'] or 'none'}",
    ]
    if "faults" in s:
        lines += [
            f"  faults injected {s['faults_injected']}, detected and recovered {s['faults_ok']}",
            f"  failsafes with no fault: {len(s['unexplained_failsafes'])}; active at the end: "
            f"{s['active_at_end'] or 'none'}",
            f"  tension failsafes (slack / overload) {s['tension_failsafes']}; a tether slack "
            f"{100 * s['slack_time_fraction']:.2f} % of the time; altitude "
            f"{s['altitude_range_m'][0]:.1f}-{s['altitude_range_m'][1]:.1f} m",
            f"  descents for the weather (wind beyond envelope at a mean wind of "
            f"{ENVELOPE[1] - WEATHER_MARGIN:g}+ m/s): {len(s.get('weather_descents', []))}",
            f"  operator commands {s['commands_sent']}, acks {s['command_acks']}; "
            f"events {s['events']}; sync gaps {s['sync_gaps']}",
        ]
        for r in s["faults"]:
            if not r["ok"]:
                lines.append(
                    f"  NOT OK: {r['case']} at {r['start']:.0f} s: fired {r['fired']}, "
                    f"detected after {r['detected_after_s']}, "
                    f"recovered after {r['recovered_after_s']}"
                )
    return "\n".join(lines)


def _handler(args) -> int:
    from tools.cli_args import UsageError

    layers = checked_param_files(args)  # a bad --gains or --params refused before anything starts
    if not (math.isfinite(args.scale) and 0.0 <= args.scale <= 3.0):
        raise UsageError(f"--scale {args.scale:g}: expected a Dryden scale in [0, 3]")
    if args.vehicle:  # a bad vehicle file is refused before anything starts
        from plant_sim.vehicle import load_vehicle

        if args.realtime:
            raise UsageError("--vehicle: the lockstep soak's only (the real-time soak flies "
                             "the default vehicle)")  # fmt: skip
        load_vehicle(args.vehicle)
    if args.stop_at is not None:
        if args.realtime:
            raise UsageError("--stop-at: the lockstep soak's only")
        if not (math.isfinite(args.stop_at) and 0.0 < args.stop_at <= args.hours * 3600.0):
            raise UsageError(f"--stop-at {args.stop_at:g}: expected seconds in (0, "
                             f"{args.hours * 3600.0:g}], inside the --hours plan")  # fmt: skip
    out = Path(args.out)
    if args.realtime:
        from tools.experiments.soak_realtime import format_realtime_soak, run_realtime_soak

        s = run_realtime_soak(args.minutes, out, gains=args.gains)
        print(format_realtime_soak(s))
        return 0 if s["ok"] else 1

    def progress(t, total):
        if t % 600.0 >= 10.0:
            return
        print(f"  soak t = {t / 3600:.2f} h of {total / 3600:g} h", file=sys.stderr, flush=True)

    s = run_lockstep_soak(args.hours, args.seed, out, gains=args.gains, log_rate=args.log_rate,
                          progress=progress, layers=layers, scale=args.scale,
                          vehicle=args.vehicle, stop_at=args.stop_at)  # fmt: skip
    print(format_soak(s))
    why = soak_failures(s)
    print("PASS" if not why else "FAIL: " + "; ".join(why))
    return 0 if not why else 1


def add_parser(subparsers):
    p = subparsers.add_parser(
        "soak", help="long rehearsals: lockstep with random faults, or real time under flood",
        description=__doc__.splitlines()[0],
    )  # fmt: skip
    p.add_argument("--out", required=True)
    p.add_argument("--hours", type=float, default=6.0, help="lockstep: simulated hours")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--log-rate", type=float, default=10.0, help="Hz of the CSV logs")
    p.add_argument("--realtime", action="store_true", help="processes, wall clock, flooded")
    p.add_argument("--minutes", type=float, default=10.0, help="real time: wall minutes")
    p.add_argument("--gains", default=None, help="gain schedule .parm (default: designed)")
    p.add_argument("--vehicle", default=None,
                   help="lockstep: vehicle TOML file (default: bat35); give its schedule "
                   "in --gains")  # fmt: skip
    p.add_argument("--params", action="append", default=None,
                   help=PARAMS_HELP + " (lockstep: over the gains and the rig.parm, e.g. a "
                   "TG_ENABLE 1 layer)")  # fmt: skip
    p.add_argument("--stop-at", type=float, default=None,
                   help="lockstep: s; fly only the start of the --hours plan (the same wind, "
                   "faults and commands), to replay it with other layers")  # fmt: skip
    p.add_argument(
        "--scale",
        type=float,
        default=TURBULENCE,
        help=f"lockstep: Dryden turbulence scale (default {TURBULENCE:g})",
    )
    p.set_defaults(func=_handler)
    return p
