"""``lta faults``: the failsafe table, rehearsed: every fault the plant can inject, one short
lockstep run each (the same plant and firmware as ``lta sim``), and what the firmware did.

Each case of :data:`FAULT_TABLE` is a scenario (written to ``DIR/<case>/scenario.toml``,
so it can be flown again with ``lta hil``): hold at the trim of 8 m/s, 150 m, 5 deg with
light turbulence and noisy sensors, the fault at ``FAULT_START`` for its duration. The
report (``DIR/faults.md``, ``faults.csv``, ``faults.json``, one PNG per case) gives, per
case: the failsafe that fired and how long after the fault began, its action, the worst
tension, the altitude excursion from the set-point, and how long after the fault cleared
the firmware recovered. A case passes when the expected rule fired within its stated time,
no tether went slack and no tension passed the working limit (unless the fault is one of
those), and every failsafe had cleared by the end.
"""

from __future__ import annotations

import csv
import json
import math
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from firmware.failsafe import ACTION_RANK, rule_table
from plant_sim.scenario import load_scenario, write_scenario
from tools.cli_args import PARAMS_HELP, checked_param_files
from tools.experiments.run_metrics import SLACK_TENSION_N, read_truth
from tools.json_out import json_ready
from tools.rig.closed_loop import run_in_process

FAULT_START = 20.0  # s
RECOVERY_MARGIN = 15.0  # s of run after the fault ends: FS_RECOV_S and the settling
BASE = {
    "run": {"duration": 50.0, "seed": 11, "control_rate": 100.0},
    "initial": {"altitude": 150.0, "pitch": 5.0, "roll": 0.0},
    "wind": {"mean_speed": 8.0, "reference_height": 150.0, "turbulence_scale": 0.5},
    "sensors": {"noise": True},
}
BASE_WIND = BASE["wind"]["mean_speed"]


@dataclass(frozen=True)
class FaultCase:
    """One row of the failsafe table.

    ``expect``: the rules of which one must fire (empty: none may; the fault is tolerated);
    ``within_s``: the stated detection time after the fault starts; ``action``: the action
    of the rule that fires; ``setpoints``: operator set-points of the run (some faults only
    show while the winches move).
    """

    name: str
    fault: dict
    expect: tuple[str, ...]
    within_s: float
    action: str
    setpoints: tuple[dict, ...] = ()
    duration: float = 10.0
    tether_fault: bool = False  # slack / overload is the fault itself, or its known result
    mavlink: bool = False  # needs a ground station heartbeat on the link
    note: str = ""
    extra: dict = field(default_factory=dict)
    #: rules that also detect the fault, where the expected one need not fire: a slip at
    #: high wind pays a taut line out without slackening it, and only the slip rule sees it
    also: tuple[str, ...] = ()


def _c(name, kind, expect, within, action, **kw):
    target = kw.pop("target", None)
    params = kw.pop("params", {})
    fault = {"kind": kind, **({"target": target} if target else {}), **params}
    return FaultCase(name, fault, tuple(expect), within, action, **kw)


STEP_UP = ({"time": FAULT_START, "altitude": 155.0},)
# Detection times are stated from the parameter defaults: FS_SENS_TMO 0.5 s, FS_FRZ_TMO
# 1 s, FS_DRV_TMO 0.5 s, FS_BUS_TMO 0.3 s, FS_INNOV_S 0.3 s, FS_GCS_TMO 5 s, the 20 Hz
# failsafe task (+0.05 s) and, for the drives, the 10 Hz heartbeat (+0.1 s).
FAULT_TABLE: tuple[FaultCase, ...] = (
    _c("imu_dropout", "sensor_dropout", ["IMU lost"], 0.6, "lock", target="imu"),
    _c("imu_freeze", "sensor_freeze", ["IMU lost"], 1.6, "lock", target="imu"),
    _c("imu_nan", "sensor_nan", ["IMU lost"], 0.6, "lock", target="imu"),
    _c("imu_out_of_range", "sensor_out_of_range", ["IMU lost"], 0.6, "lock", target="imu",
       params={"signal": "Pitch", "value": 120.0}),
    _c("imu_bias", "sensor_bias", ["attitude inconsistent"], 1.0, "fallback", target="imu",
       params={"signal": "Pitch", "bias": 3.0}),
    _c("imu_drift", "sensor_drift", ["attitude inconsistent"], 4.0, "fallback", target="imu",
       params={"signal": "Pitch", "rate": 1.0}),
    _c("imu_noise", "sensor_noise", ["attitude inconsistent"], 1.5, "fallback", target="imu",
       params={"signal": "Pitch", "sigma": 3.0}),
    _c("altimeter_dropout", "sensor_dropout", ["altimeter lost"], 0.6, "fallback",
       target="altimeter"),
    _c("altimeter_freeze", "sensor_freeze", ["altimeter lost"], 1.6, "fallback",
       target="altimeter"),
    _c("altimeter_nan", "sensor_nan", ["altimeter lost"], 0.6, "fallback", target="altimeter"),
    _c("altimeter_bias", "sensor_bias", ["altitude inconsistent"], 1.0, "fallback",
       target="altimeter", params={"signal": "Altitude", "bias": 5.0}),
    _c("altimeter_drift", "sensor_drift", ["altitude inconsistent"], 5.0, "fallback",
       target="altimeter", params={"signal": "Altitude", "rate": 0.5}),
    _c("altimeter_noise", "sensor_noise", ["altitude inconsistent"], 1.5, "fallback",
       target="altimeter", params={"signal": "Altitude", "sigma": 3.0}),
    _c("gnss_dropout", "sensor_dropout", ["GNSS lost"], 0.6, "fallback", target="gnss"),
    _c("anemometer_dropout", "sensor_dropout", ["anemometer lost"], 3.2, "warn",
       target="anemometer"),
    _c("loadcell_dropout", "sensor_dropout", ["load cell 2 lost"], 0.6, "hold",
       target="loadcell2"),
    _c("drive_silent", "drive_silent", ["winch 2 silent"], 0.7, "lock", target="winch2"),
    _c("drive_error", "drive_error", ["winch 1 error"], 0.8, "lock", target="winch1",
       params={"error": 0x40}),
    _c("drive_stall", "drive_stall", ["winch 3 tracking"], 3.0, "lock", target="winch3",
       params={"fraction": 0.0}, setpoints=STEP_UP),
    _c("drive_runaway", "drive_runaway", ["winch 3 tracking"], 2.5, "lock", target="winch3",
       params={"offset": 0.3}),
    _c("tether_slack", "tether_slack", ["tether 1 slack"], 2.0, "relieve", target="winch1",
       params={"speed": 1.2}, duration=2.0, tether_fault=True, also=("tether 1 slip",),
       note="the line slips off its drum at 1.2 m/s, faster than the winch can reel in "
       "(slower slips the closed loop takes up unnoticed)"),
    _c("tension_limit", "wind_gust", ["tether 1 overload"], 5.0, "relieve",
       params={"amplitude": 8.0}, tether_fault=True, extra={"FS_TENS_MAX": 1000.0},
       note="an 8 m/s gust against FS_TENS_MAX lowered to 1000 N: the closed loop keeps "
       "8 m/s tensions far below the 12 kN working limit (and a line drawn in, kind "
       "tether_overload, pitches the nose down and lowers the tension)"),
    _c("bus_silent", "bus_silent", ["CAN bus silent"], 0.4, "lock"),
    _c("bus_loss", "bus_loss", ["CAN bus degraded"], 2.1, "hold", params={"rate": 0.3}),
    _c("bus_delay", "bus_delay", ["CAN bus silent"], 0.4, "lock", params={"periods": 50},
       note="a 0.5 s delay starts as a 0.5 s silence"),
    _c("bus_duplicate", "bus_duplicate", ["CAN duplicates"], 2.1, "warn"),
    _c("bus_reorder", "bus_reorder", [], 0.0, "none",
       note="tolerated: the firmware reads a period's frames in any order"),
    _c("bus_junk", "bus_junk", ["CAN junk"], 2.1, "warn", params={"frames": 20}),
    _c("wind_gust", "wind_gust", [], 0.0, "none", params={"amplitude": 5.0}),
    _c("wind_eog", "wind_gust", [], 0.0, "none", params={"amplitude": 6.0, "shape": "iec_eog"},
       duration=10.5),
    _c("wind_direction", "wind_direction", [], 0.0, "none",
       params={"change": 30.0, "ramp": 5.0}),
    _c("wind_turbulence", "wind_turbulence", [], 0.0, "none", params={"scale": 1.5}),
    _c("wind_over_envelope", "wind_over_envelope", ["wind beyond envelope"], 125.0, "descend",
       params={"speed": 28.0, "ramp": 120.0}, duration=300.0, tether_fault=True,
       note="a storm building to 28 m/s over two minutes and dying down over two; known: "
       "as the wind falls through 15-12 m/s (the buoyancy/aerodynamic transition of this "
       "vehicle) the altitude loop pays out to hold altitude and the aft tethers go slack "
       "until the relief reels them in"),
    _c("link_cut", "link_cut", ["ground link lost"], 6.2, "hold", mavlink=True),
)  # fmt: skip


def case_scenario(case: FaultCase, wind: float | None = None) -> dict:
    """The scenario of a case, as the dictionary of its TOML file (at mean wind ``wind``
    m/s instead of the table's 8 m/s, if given)."""
    sc = json.loads(json.dumps(BASE))
    if wind is not None:
        sc["wind"]["mean_speed"] = float(wind)
    sc["run"]["duration"] = FAULT_START + case.duration + RECOVERY_MARGIN
    sc["faults"] = [{**case.fault, "start": FAULT_START, "duration": case.duration}]
    if case.setpoints:
        sc["setpoints"] = [dict(s) for s in case.setpoints]
    return sc


class _Gcs:
    """A ground station in the run's time: a HEARTBEAT every simulated second."""

    def __init__(self):
        from groundstation.vehicle import mavlink

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, 255, 190)
        self.heartbeat = self.mav.heartbeat_encode(6, 8, 0, 0, 4).pack(self.mav)
        self.link = None

    def attach(self, fc):
        from firmware.mavlink.link import MavlinkLink

        self.link = MavlinkLink(fc, f"udpout:127.0.0.1:{self.port}")

    def on_period(self, k, _bus):
        if k % 100 == 0 and self.link is not None:
            self.sock.sendto(self.heartbeat, ("127.0.0.1", self.link.local_address[1]))
        while True:
            try:
                self.sock.recv(65536)
            except OSError:
                break

    def close(self):
        if self.link is not None:
            self.link.close()
        self.sock.close()


def _trim_tension(sc, wind: float | None = None) -> float:
    """The largest tether tension (N) of the trim a scenario starts at (at ``wind``)."""
    from dataclasses import replace

    from plant_sim.trim import trim_for_scenario
    from plant_sim.vehicle import load_vehicle

    if wind is not None:
        sc = replace(sc, wind=replace(sc.wind, mean_speed=wind))
    return float(np.max(trim_for_scenario(load_vehicle(sc.vehicle_file), sc).tension))


def run_case(
    case: FaultCase, params: dict[str, float], out_dir: Path, wind: float | None = None
) -> dict:
    """Fly one case; returns its row of the table."""
    from firmware.parameters import read_layers, write_parm
    from tools.rig.hil import prepare_params

    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "scenario.toml"
    write_scenario(path, case_scenario(case, wind))
    sc = load_scenario(path)
    # written every time: a case flown again into the same folder with other layers must
    # fly those, not the parameters of the run before
    gains_path = out_dir / "gains.parm"
    write_parm(gains_path, params, "gain schedule")
    _, rig = prepare_params(sc, out_dir, str(gains_path))
    values = {**read_layers([gains_path, rig], require=False), **case.extra}
    if wind is not None and "FS_TENS_MAX" in case.extra:
        # A lowered working limit is stated against the table's 8 m/s trim: at another
        # wind it is the same multiple of that wind's trim tension.
        values["FS_TENS_MAX"] = round(
            case.extra["FS_TENS_MAX"] * _trim_tension(sc) / _trim_tension(sc, BASE_WIND), -1
        )
    gcs = _Gcs() if case.mavlink else None
    t0 = time.perf_counter()
    try:
        r = run_in_process(
            sc,
            values,
            out_dir,
            on_period=gcs.on_period if gcs else None,
            attach=gcs.attach if gcs else None,
            tap_bus=False,
        )
    finally:
        if gcs is not None:
            gcs.close()
    wall = time.perf_counter() - t0
    return evaluate(case, r, out_dir, values, wall)


def evaluate(case: FaultCase, result: dict, out_dir: Path, params: dict, wall: float) -> dict:
    fs = result["firmware"]["failsafes"]
    t_end = FAULT_START + case.duration
    fired = []  # (rule, detected s, recovered s)
    for name, hist in fs["history"].items():
        for det, rec, _detail in hist:
            if det >= FAULT_START - 1e-9:
                fired.append((name, det, rec))
    fired.sort(key=lambda f: f[1])
    before = [n for n, h in fs["history"].items() for d, _, _ in h if d < FAULT_START]
    first = next((f for f in fired if f[0] in case.expect + case.also), None)
    truth = read_truth(out_dir / "truth.csv")
    t = truth["t_s"]
    tens = np.stack([truth[k] for k in truth if k.startswith("tension_")], axis=1)
    fw = read_truth(out_dir / "firmware_log.csv")
    sp_alt = np.interp(t, fw["t_s"], fw["sp_alt"])
    alt = -truth["z"]
    win = t >= FAULT_START
    tens_max_limit = params.get("FS_TENS_MAX", 12000.0)
    recovered = [f[2] for f in fired]
    all_cleared = not fs["active"]
    last_clear = max((r for r in recovered if r is not None), default=None)
    if first is not None:
        action = _action_of(first[0])  # the rule that fired decides
    else:
        action = "-" if case.expect else case.action
    row = {
        "case": case.name,
        "fault": case.fault["kind"]
        + (f" {case.fault['target']}" if "target" in case.fault else ""),
        "expected": " or ".join(case.expect) if case.expect else "none (tolerated)",
        "within_s": case.within_s,
        "fired": ", ".join(sorted({f[0] for f in fired})) or "none",
        "detected_after_s": None if first is None else round(first[1] - FAULT_START, 3),
        "action": action,
        "worst_tension_N": float(tens[win].max()),
        "min_tension_N": float(tens[win].min()),
        "altitude_excursion_m": float(np.max(np.abs(alt[win] - sp_alt[win]))),
        "recovered_after_s": None if last_clear is None else round(last_clear - t_end, 3),
        "all_cleared": all_cleared,
        "false_alarms_before": before,
        "wall_s": round(wall, 2),
        "note": case.note,
    }
    problems = []
    if case.expect:
        if first is None:
            problems.append(f"none of {case.expect} fired")
        elif first[1] - FAULT_START > case.within_s + 1e-6:
            problems.append(f"detected after {first[1] - FAULT_START:.2f} s > {case.within_s} s")
    else:
        serious = [f for f in fired if ACTION_RANK.get(_action_of(f[0]), 0) > 0]
        if serious:
            problems.append(f"unexpected failsafes {sorted({f[0] for f in serious})}")
    if before:
        problems.append(f"failsafes before the fault: {sorted(set(before))}")
    if not case.tether_fault:
        if row["min_tension_N"] < SLACK_TENSION_N:
            problems.append(f"tether slack ({row['min_tension_N']:.0f} N)")
        if row["worst_tension_N"] > tens_max_limit:
            problems.append(f"tension {row['worst_tension_N']:.0f} N above the working limit")
    if not all_cleared:
        problems.append(f"still active at the end: {fs['active']}")
    row["pass"] = not problems
    row["problems"] = "; ".join(problems)
    _plot_case(case, truth, fw, fired, out_dir / f"{case.name}.png")
    return row


def _action_of(rule_name: str) -> str:
    return rule_table().get(rule_name, "warn")


def _plot_case(case, truth, fw, fired, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = truth["t_s"]
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    ax[0].plot(t, -truth["z"], label="altitude")
    ax[0].plot(fw["t_s"], fw["sp_alt"], "--", label="set-point")
    ax[0].set_ylabel("altitude, m")
    ax[1].plot(t, np.degrees(truth["theta"]), label="pitch")
    ax[1].plot(fw["t_s"], np.degrees(fw["sp_pitch"]), "--", label="set-point")
    ax[1].set_ylabel("pitch, deg")
    for k in truth:
        if k.startswith("tension_"):
            ax[2].plot(t, truth[k], label=k.removeprefix("tension_").removesuffix("_N"))
    ax[2].set_ylabel("tension, N")
    ax[2].set_xlabel("time, s")
    for a in ax:
        a.axvspan(FAULT_START, FAULT_START + case.duration, color="tab:red", alpha=0.12)
        for _, det, rec in fired:
            a.axvline(det, color="tab:red", lw=0.8)
            if rec is not None:
                a.axvline(rec, color="tab:green", lw=0.8)
        a.grid(True, alpha=0.3)
        a.legend(loc="upper right", fontsize=7)
    ax[0].set_title(
        f"{case.name}: {case.fault['kind']} (shaded); red: failsafe, green: recovered", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


COLUMNS = (
    "case", "fault", "expected", "within_s", "fired", "detected_after_s", "action",
    "worst_tension_N", "min_tension_N", "altitude_excursion_m", "recovered_after_s", "pass",
    "problems",
)  # fmt: skip


def format_table(rows: list[dict]) -> str:
    head = (
        "| case | fault | detected after (s) | within (s) | failsafe | action | worst tension (N) "
        "| min tension (N) | altitude excursion (m) | recovered after (s) | pass |"
    )
    out = [head, "|" + "---|" * 11]
    for r in rows:
        det = "-" if r["detected_after_s"] is None else f"{r['detected_after_s']:.2f}"
        rec = "-" if r["recovered_after_s"] is None else f"{r['recovered_after_s']:.2f}"
        out.append(
            f"| {r['case']} | {r['fault']} | {det} | {r['within_s']:g} | {r['fired']} | "
            f"{r['action']} | {r['worst_tension_N']:.0f} | {r['min_tension_N']:.0f} | "
            f"{r['altitude_excursion_m']:.2f} | {rec} | {'PASS' if r['pass'] else 'FAIL'} |"
        )
    return "\n".join(out)


def run_table(
    out_dir: Path,
    gains: str | None = None,
    only=None,
    progress=print,
    wind: float | None = None,
    layers=(),
) -> list[dict]:
    """Fly the table's cases (``only``: these), with the gains (``gains``, default designed)
    and the ``layers`` (``--params`` files) over them; returns the rows, and writes
    ``faults.json``, ``faults.csv`` and ``faults.md`` in ``out_dir``."""
    from firmware.parameters import read_layers, read_parm
    from tools.rig.hil import prepare_params

    out_dir.mkdir(parents=True, exist_ok=True)
    cases = [c for c in FAULT_TABLE if not only or c.name in only]
    unknown = sorted(set(only or ()) - {c.name for c in FAULT_TABLE})
    if unknown:
        raise ValueError(
            f"--only: unknown case {unknown[0]!r}; expected one of {[c.name for c in FAULT_TABLE]}"
        )
    if gains is None:
        base = out_dir / "_base"
        base.mkdir(exist_ok=True)
        write_scenario(base / "scenario.toml", case_scenario(cases[0], wind))
        gains_path, _ = prepare_params(load_scenario(base / "scenario.toml"), base, None)
    else:
        gains_path = Path(gains)
    params = {**read_parm(gains_path), **read_layers(list(layers), require=False)}
    rows = []
    for i, case in enumerate(cases):
        row = run_case(case, params, out_dir / case.name, wind)
        rows.append(row)
        progress(
            f"  [{i + 1}/{len(cases)}] {case.name}: {'PASS' if row['pass'] else 'FAIL'} "
            f"{row['fired']} after {row['detected_after_s']} s ({row['wall_s']:.1f} s wall)"
            + (f"  {row['problems']}" if row["problems"] else "")
        )
    (out_dir / "faults.json").write_text(json.dumps(json_ready(rows), indent=2))
    with (out_dir / "faults.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    schedule = (
        f"`{gains}`"
        if gains is not None
        else "the default design (the paper's), made for the table's scenario"
    )
    md = [
        "# Failsafe table, rehearsed",
        "",
        f"Each case: hold at 150 m, {BASE_WIND if wind is None else wind:g} "
        f"m/s; the fault from t = {FAULT_START:g} s for its "
        "duration (scenario in `<case>/scenario.toml`, plot in `<case>/<case>.png`).",
        "",
        f"Gain schedule: {schedule}.",
        *(
            ["", "Parameter layers over the gains: " + ", ".join(f"`{x}`" for x in layers) + "."]
            if layers
            else []
        ),  # fmt: skip
        "",
        format_table(rows),
        "",
    ]
    md += [f"- {r['case']}: {r['problems']}" for r in rows if r["problems"]]
    (out_dir / "faults.md").write_text("\n".join(md) + "\n")
    return rows


def _envelope_wind(text: str) -> float:
    import argparse

    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not 4.0 <= v <= 25.0:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected a mean wind speed in m/s inside the 4-25 m/s envelope"
        )
    return v


def _handler(args) -> int:
    layers = checked_param_files(args)  # a bad --gains or --params refused before anything starts
    rows = run_table(Path(args.out), args.gains, args.only, wind=args.wind, layers=layers)
    print(format_table(rows))
    print(
        f"\n{sum(r['pass'] for r in rows)}/{len(rows)} cases pass; report in {args.out}/faults.md"
    )
    return 0 if all(r["pass"] for r in rows) else 1


def add_parser(subparsers):
    p = subparsers.add_parser(
        "faults",
        help="rehearse the failsafe table: every fault, one lockstep run each",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--gains", default=None, help="gain schedule .parm (default: designed)")
    p.add_argument("--params", action="append", default=None,
                   help=PARAMS_HELP + " (over the gains, e.g. a controller's schedule and a "
                   "TG_ENABLE 1 layer)")  # fmt: skip
    p.add_argument("--only", nargs="+", default=None, metavar="CASE", help="run these cases")
    p.add_argument(
        "--wind",
        type=_envelope_wind,
        default=None,
        metavar="M/S",
        help="fly the table at this mean wind (4-25 m/s; default 8, the table's stated times)",
    )
    p.set_defaults(func=_handler)
    return p
