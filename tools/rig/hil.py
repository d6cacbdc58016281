"""``lta hil``: the hardware-in-the-loop rehearsal; ``lta sim --scenario``: the same in one
process.

The launcher validates the scenario, makes the firmware's parameters (the gain schedule of
``lta design`` and the rig's calibration), picks the CAN transport (``--can``; otherwise
SocketCAN ``vcan0`` where the kernel has it, otherwise the embedded hub on 127.0.0.1),
starts the firmware process and the plant process, records the CAN traffic with
python-can's logger, waits for the run, stops everything it started (also on Ctrl-C or
SIGTERM), and writes the metrics and plots.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from firmware.can.database import CanCodec
from firmware.can.transport import open_bus, open_recorder, vcan0_available
from firmware.parameters import ParameterError, missing_required, read_layers, write_parm
from plant_sim.errors import PlantError
from plant_sim.scenario import Scenario, load_scenario
from plant_sim.trim import trim_for_scenario
from plant_sim.vehicle import load_vehicle
from tools.cli_args import PARAMS_HELP, positive_float
from tools.design.schedule_builder import build_schedule, rig_params, schedule_params
from tools.experiments.run_metrics import (
    format_metrics,
    json_ready,
    plot_run,
    read_truth,
    run_metrics,
    write_metrics,
)
from tools.rig.can_hub import DEFAULT_KIND, KINDS, start_hub
from tools.rig.closed_loop import run_in_process
from tools.rig.processes import BusMonitor, how_it_ended, stop_processes

RIG_FAILED_STATUS = 3  # lta hil's exit status when a process of the rig ended before the run
STOP_GRACE_S = 2.0  # s: the survivors hear a loss (FS_BUS_TMO, 0.3 s) before they are stopped
FREE_RUN_AFTER_S = 0.5  # s of wall time unanswered: the plant steps on (a restart's gap)
# s of wall time from the kill to the new firmware process: the flight computer's reboot
# (bootloader, clocks, peripherals). Without it the gap would be only the new process's
# start-up, which a fast machine makes shorter than the drives' watchdog.
REBOOT_S = 1.0
POLL_S = 0.1  # s: how often the launcher looks at its processes
CORE = ("hub", "firmware", "plant")  # the run cannot go on without any of them
RESTART_DIR = "firmware_restart"  # the restarted firmware's log and status, in --out
UCMD_COLUMNS = ("ucmd_fore", "ucmd_aft_stbd", "ucmd_aft_port")  # truth.csv's winch speeds

log = logging.getLogger("hil")


class LaunchError(PlantError):
    """The rehearsal could not be started or did not finish (the message says why)."""


def prepare_params(
    scenario: Scenario, out_dir: Path, gains: str | None, *, design: bool = True
) -> tuple[Path | None, Path]:
    """Write ``gains.parm`` (unless given, or ``design`` False: then None, the schedule
    being in a parameter layer over it) and ``rig.parm`` into out_dir."""
    vehicle = load_vehicle(scenario.vehicle_file)
    if gains is None and not design:
        gains_path = None
    elif gains is None:
        print("  designing the gain schedule (trim + LQR + PI at each wind speed) ...", flush=True)
        designs = build_schedule(vehicle)
        gains_path = out_dir / "gains.parm"
        write_parm(gains_path, schedule_params(designs), "gain schedule made by lta hil")
    else:
        gains_path = Path(gains)
    rig_path = out_dir / "rig.parm"
    write_parm(rig_path, _rig_values(scenario, vehicle), "rig calibration")
    return gains_path, rig_path


def _rig_values(scenario: Scenario, vehicle=None) -> dict[str, float]:
    vehicle = vehicle or load_vehicle(scenario.vehicle_file)
    tr = trim_for_scenario(vehicle, scenario)
    return rig_params(vehicle, tr, sensor_noise=scenario.sensor_noise)


def param_files(files) -> list[str]:
    """The ``--params`` files as a list (None, one path or several)."""
    if files is None:
        return []
    return [str(files)] if isinstance(files, str | Path) else [str(f) for f in files]


def check_params(scenario: Scenario, files: list[str]) -> None:
    """Refuse, before anything starts, ``--params`` files that are bad or, layered on the
    scenario's rig calibration, lack what the firmware needs (ParameterError, one line)."""
    if not files:
        return
    user = read_layers(files, require=False)
    why = missing_required({**_rig_values(scenario), **user})
    if why:
        raise ParameterError(f"--params {' '.join(files)}: {why}")


def layered_params(scenario: Scenario, out_dir: Path, files: list[str]) -> list[Path]:
    """The firmware's ``--params`` layers: without files, the designed ``gains.parm`` and
    the scenario's ``rig.parm``; with files, ``rig.parm`` first and the files over it in
    the order given (a later value wins)."""
    if not files:
        return list(prepare_params(scenario, out_dir, None))
    _, rig = prepare_params(scenario, out_dir, files[0])
    return [rig, *(Path(f) for f in files)]


def finish(scenario: Scenario, out_dir: Path, title: str, summary: dict | None = None) -> dict:
    vehicle = load_vehicle(scenario.vehicle_file)
    truth = read_truth(out_dir / "truth.csv")
    m = run_metrics(
        truth, scenario, vehicle.get("tethers", "working_load"), vehicle.get("winch", "speed_limit")
    )
    write_metrics(out_dir, m)
    logs = [out_dir / "firmware_log.csv", out_dir / RESTART_DIR / "firmware_log.csv"]
    plot_run(truth, logs, scenario, out_dir / "run.png", title, summary=summary)
    return m


class Rig:
    """The processes of one rehearsal and what became of them (``rig_status.json``).

    Each entry: name, pid, command, when it started and ended (wall s since the launch,
    simulated s of the last sync frame the launcher saw), how it ended (``exit status N``
    or ``signal SIGKILL``) and whether that was the run's own end (``expected``).
    """

    def __init__(self, out_dir: Path, monitor_sim):
        self.path = out_dir / "rig_status.json"
        self.sim = monitor_sim  # callable: simulated time now (s) or None
        self.t0 = time.monotonic()
        self.procs: dict[str, subprocess.Popen] = {}
        self.entries: dict[str, dict] = {}
        self.failure: dict | None = None
        self.lost: list[dict] = []  # processes that ended before the run, in order
        self.restarts: list[dict] = []

    def wall(self) -> float:
        return time.monotonic() - self.t0

    def started(self, name: str, proc: subprocess.Popen, cmd: list[str]) -> None:
        self.procs[name] = proc
        self.entries[name] = {
            "name": name, "pid": proc.pid, "command": cmd,
            "started_wall_s": self.wall(), "started_sim_s": self.sim(),
            "ended_wall_s": None, "ended_sim_s": None, "how": "running",
            "returncode": None, "expected": None,
        }  # fmt: skip
        self.write()

    def ended(self, name: str, expected: bool, note: str | None = None) -> dict:
        """Record that ``name`` has ended (it must have: the return code is read)."""
        e = self.entries[name]
        rc = self.procs[name].poll()
        e.update(ended_wall_s=self.wall(), ended_sim_s=self.sim(), returncode=rc,
                 how=how_it_ended(rc), expected=expected)  # fmt: skip
        if note:
            e["note"] = note
        if not expected:
            self.lost.append(e)
        self.write()
        return e

    def rename(self, old: str, new: str) -> None:
        self.procs[new] = self.procs.pop(old)
        self.entries[new] = self.entries.pop(old)
        self.entries[new]["name"] = new

    def write(self) -> None:
        data = {
            "valid": not self.lost,
            "exit_status": RIG_FAILED_STATUS if self.lost else 0,
            "lost": [
                {k: e[k] for k in ("name", "how", "ended_sim_s", "ended_wall_s")} for e in self.lost
            ],  # fmt: skip
            "restarts": self.restarts,
            "processes": list(self.entries.values()),
        }
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(json_ready(data), indent=2))
        tmp.replace(self.path)  # a reader never sees half a file


def _describe(e: dict) -> str:
    sim = "?" if e["ended_sim_s"] is None else f"{e['ended_sim_s']:.2f}"
    return (
        f"the {e['name']} process (pid {e['pid']}) ended before the run: {e['how']}, at "
        f"t = {sim} s simulated, {e['ended_wall_s']:.1f} s of wall time after the launch"
    )


def run_hil(
    scenario_path: str,
    out_dir: Path,
    *,
    realtime=False,
    duration=None,
    can_spec=None,
    gains=None,
    trace="can_trace.log",
    cmd_latency=0,
    loop_delay_ms=0.0,
    gs_script=None,
    restart_firmware_at=None,
    hub_kind=DEFAULT_KIND,
) -> dict:
    """Run one rehearsal.

    Parameters
    ----------
    gains : str, Path, list or None
        The ``--params`` files, layered in order over the scenario's rig calibration
        (None: a gain schedule is designed). Checked before anything starts.
    gs_script : str or None
        The operator flies it: the firmware starts without its mission, and ``lta gs run
        SCRIPT`` connects over MAVLink (UDP on 127.0.0.1), records ``session.tlog`` and
        plots it into ``session/``.
    restart_firmware_at : float or None
        Simulated s at which the firmware process is killed (SIGKILL) and a new one
        started with ``--resume`` (its files in ``firmware_restart/``); the plant steps on
        without commands meanwhile (its free run).

    Returns
    -------
    dict
        The metrics, with ``valid`` False (and ``rig``, the processes that ended before
        the run) when a process of the rig ended before the run; ``rig_status.json``.
    """
    scenario = load_scenario(scenario_path)  # fails before anything starts
    if duration is not None and duration > scenario.duration:
        raise LaunchError(f"--duration {duration} s: beyond the scenario's {scenario.duration} s")
    run_len = duration or scenario.duration
    if restart_firmware_at is not None and not 0 < restart_firmware_at < run_len:
        raise LaunchError(
            f"--restart-firmware-at {restart_firmware_at:g} s: expected a time inside the "
            f"run (0, {run_len:g}) s"
        )
    files = param_files(gains)
    check_params(scenario, files)
    out_dir.mkdir(parents=True, exist_ok=True)
    layers = layered_params(scenario, out_dir, files)
    hub = None
    monitor = None
    procs: list[subprocess.Popen] = []
    sync = CanCodec().message("Plant_Sync")
    rig = Rig(out_dir, lambda: None if monitor is None else monitor.sim_s)

    def stop_all(*_):
        stop_processes(procs)
        if monitor is not None:
            monitor.stop()
        if hub is not None:
            hub.stop()

    old_term = signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    t0 = time.monotonic()
    interrupted = False
    try:
        if can_spec is None:
            if vcan0_available():
                can_spec = "socketcan:vcan0"
            else:
                hub = start_hub(kind=hub_kind)
                rig.started("hub", hub.proc, list(hub.proc.args))
                can_spec = hub.spec
        print(f"  CAN transport: {can_spec}", flush=True)
        recorder = open_recorder(out_dir / trace) if trace else None
        monitor = BusMonitor(
            open_bus(can_spec), recorder, sync.frame_id,
            lambda data: sync.decode(data)["Sim_Time_us"] * 1e-6,
        )  # fmt: skip
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        py = sys.executable

        def launch(name: str, cmd: list[str]) -> subprocess.Popen:
            proc = subprocess.Popen(cmd, env=env)
            procs.append(proc)
            rig.started(name, proc, cmd)
            return proc

        fw_cmd = [py, "-m", "firmware", "--can", can_spec]
        for f in layers:
            fw_cmd += ["--params", str(f)]
        fw_cmd += ["--loop-delay-ms", str(loop_delay_ms)]
        # The parameters the operator sets persist here, for a process that replaces this one.
        fw_cmd += ["--param-file", str(out_dir / "gcs.parm")]
        gs = None
        if gs_script is None:
            fw_cmd += ["--mission", str(scenario_path), "--autostart"]
        else:
            port = _free_udp_port()
            fw_cmd += ["--mavlink", f"udpout:127.0.0.1:{port}"]
            gs = launch("ground station", [
                py, "-m", "groundstation", "run", str(gs_script),
                "--connect", f"udpin:127.0.0.1:{port}",
                "--tlog", str(out_dir / "session.tlog"), "--plot", str(out_dir / "session"),
            ])  # fmt: skip
        plant_cmd = [
            py, "-m", "plant_sim.hil_plant", "--scenario", str(scenario_path),
            "--can", can_spec, "--out", str(out_dir), "--cmd-latency", str(cmd_latency),
        ]  # fmt: skip
        if realtime:
            fw_cmd += ["--realtime", "--duration", str(run_len)]
            plant_cmd.append("--realtime")
        elif restart_firmware_at is not None:
            plant_cmd += ["--free-run-after", str(FREE_RUN_AFTER_S)]
        if duration is not None:
            plant_cmd += ["--duration", str(duration)]
        ready = out_dir / ".firmware_ready"
        ready.unlink(missing_ok=True)
        fw = launch("firmware", [*fw_cmd, "--log-dir", str(out_dir), "--ready-file", str(ready)])
        t_wait = time.monotonic()
        while not ready.exists():
            if fw.poll() is not None:
                raise LaunchError(f"the firmware process exited with status {fw.returncode}")
            if time.monotonic() - t_wait > 60:
                raise LaunchError("the firmware did not open the CAN bus within 60 s")
            time.sleep(0.05)
        ready.unlink()
        plant = launch("plant", plant_cmd)
        gs_done = gs is None
        while True:
            # The hub first: its loss explains the other two's.
            core = [("hub", None if hub is None else hub.proc), ("firmware", fw), ("plant", plant)]
            gone = [
                (n, p) for n, p in core
                if p is not None and p.poll() is not None and rig.entries[n]["ended_wall_s"] is None
            ]  # fmt: skip
            for name, proc in gone:
                # The plant ends the run (status 0); a firmware paced in real time may end
                # at its --duration just before it (status 0); anything else is a loss.
                normal = proc.returncode == 0 and (
                    name == "plant" or (name == "firmware" and realtime)
                )
                rig.ended(name, expected=normal)
            core_lost = [e for e in rig.lost if e["name"] in CORE]
            if core_lost or plant.poll() is not None:
                break
            if not gs_done and gs.poll() is not None:
                gs_done = True
                # The operator's script may end before the run (exit 0). A ground station
                # that dies is a rehearsed fault: the firmware's link-loss failsafe acts and
                # the run goes on; the launcher reports it at the end.
                if gs.returncode != 0:
                    e = rig.ended("ground station", expected=False)
                    print(f"  {_describe(e)}; the run goes on", flush=True)
                else:
                    rig.ended("ground station", expected=True)
            sim = monitor.sim_s
            if restart_firmware_at is not None and not rig.restarts and sim is not None \
                    and sim >= restart_firmware_at:  # fmt: skip
                fw.kill()  # a crash: no clean shutdown, no status written
                fw.wait()
                time.sleep(REBOOT_S)
                rig.ended("firmware", expected=True, note="killed by --restart-firmware-at")
                rig.rename("firmware", "firmware (killed)")
                restart_dir = out_dir / RESTART_DIR
                restart_dir.mkdir(exist_ok=True)
                # The new process keeps the mission's set-points but never autostarts: it
                # arms only by the operator or FS_RESTART_ARM.
                again = [c for c in fw_cmd if c != "--autostart"]
                fw = launch("firmware", [*again, "--resume", "--log-dir", str(restart_dir)])
                rig.restarts.append({"killed_sim_s": sim, "killed_wall_s": rig.wall(),
                                     "pid": fw.pid})  # fmt: skip
                rig.write()
                print(f"  firmware killed at t = {sim:.2f} s and restarted (pid {fw.pid})",
                      flush=True)  # fmt: skip
            time.sleep(POLL_S)
        if core_lost:
            print(f"  {_describe(core_lost[0])}", flush=True)
            # The survivors hear the loss (FS_BUS_TMO) and say so before they are stopped;
            # one that ends meanwhile (its bus gone with the hub) is a loss too.
            t_grace = time.monotonic() + STOP_GRACE_S
            while time.monotonic() < t_grace:
                for name, proc in rig.procs.items():
                    e = rig.entries[name]
                    if e["ended_wall_s"] is None and proc.poll() is not None:
                        rig.ended(name, expected=False)
                time.sleep(POLL_S)
        elif gs is not None and not gs_done:
            try:
                gs_rc = gs.wait(timeout=60)
            except subprocess.TimeoutExpired:
                gs_rc = None
            if gs_rc != 0:
                print(f"  the operator session (lta gs run) ended with status {gs_rc}", flush=True)
        time.sleep(0.3)  # let the firmware answer the last sync before it is stopped
    except KeyboardInterrupt:
        interrupted = True
    finally:
        signal.signal(signal.SIGTERM, old_term)
        stop_all()
        for name, proc in rig.procs.items():
            if rig.entries[name]["ended_wall_s"] is None and proc.poll() is not None:
                rig.ended(name, expected=True, note="stopped by the launcher")
        rig.write()
    if interrupted:
        raise LaunchError("interrupted: every process the launcher started is stopped") from None
    wall = time.monotonic() - t0
    summary_path = out_dir / "plant_summary.json"
    plant_summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
    title = f"HIL rehearsal over {can_spec.split(':')[0]}: {scenario_path}"
    try:
        m = finish(scenario, out_dir, title, plant_summary)
    except (OSError, ValueError, IndexError) as exc:
        if not rig.lost:
            raise
        m = {"metrics_error": f"{type(exc).__name__}: {exc}"}  # e.g. no truth row written
    m["transport"] = can_spec.split(":")[0]
    m["wall_seconds"] = wall
    m["valid"] = not rig.lost
    if rig.lost:
        m["invalid_because"] = [_describe(e) for e in rig.lost]
    if plant_summary is not None:
        m["plant"] = {k: plant_summary[k] for k in ("sim_seconds", "x_realtime", "sync_resends")}
        if rig.restarts:
            m["firmware_gap"] = rig.restarts[0]["gap"] = _gap_report(
                out_dir, plant_summary, rig.restarts[0]
            )
            rig.write()
    write_metrics(out_dir, m)
    return m


def _gap_report(out_dir: Path, summary: dict, restart: dict) -> dict:
    """The commands' gap after a firmware restart, from the plant's record: its start, end
    and length in simulated time, and how far the shroud moved meanwhile."""
    gaps = [g for g in summary.get("command_gaps", []) if g["end_s"] > restart["killed_sim_s"]]
    if not gaps:
        return {"start_s": None, "end_s": None, "length_s": 0.0}
    g = gaps[0]
    out = {"start_s": g["start_s"], "end_s": g["end_s"], "length_s": g["end_s"] - g["start_s"]}
    try:
        truth = read_truth(out_dir / "truth.csv")
    except (OSError, ValueError, IndexError):
        return out
    t = truth["t_s"]
    inside = (t >= g["start_s"]) & (t < g["end_s"])
    if inside.any():
        alt, pitch = -truth["z"][inside], np.degrees(truth["theta"][inside])
        out["altitude_change_m"] = float(alt.max() - alt.min())
        out["pitch_change_deg"] = float(pitch.max() - pitch.min())
    # From the last watchdog expiry in the gap the drives hold the drums: speed 0.
    stops = [e["t_s"] for e in summary.get("drive_events", [])
             if e["kind"] == "watchdog" and g["start_s"] <= e["t_s"] <= g["end_s"]]  # fmt: skip
    out["watchdog_stops_s"] = stops
    if stops:
        held = (t >= max(stops)) & (t < g["end_s"])
        speed = np.column_stack([truth[k][held] for k in UCMD_COLUMNS])
        out["winch_speed_max_held_m_s"] = float(np.abs(speed).max(initial=0.0))
    return out


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _hil_handler(args) -> int:
    out = Path(args.out)
    print(f"lta hil: {args.scenario} -> {out}")
    m = run_hil(
        args.scenario,
        out,
        realtime=args.realtime,
        duration=args.duration,
        can_spec=args.can,
        gains=args.params,
        cmd_latency=args.cmd_latency,
        loop_delay_ms=args.loop_delay_ms,
        trace=args.trace,
        gs_script=args.gs_script,
        restart_firmware_at=args.restart_firmware_at,
        hub_kind=args.hub,
    )
    if "metrics_error" not in m:
        print(format_metrics(m))
    if "plant" in m:
        print(
            f"  simulated {m['plant']['sim_seconds']:.0f} s at {m['plant']['x_realtime']:.1f} x "
            f"real time over {m['transport']}"
        )
    if "firmware_gap" in m:
        g = m["firmware_gap"]
        if g["start_s"] is not None:
            print(f"  firmware restart: no commands from {g['start_s']:.2f} to {g['end_s']:.2f} s "
                  f"({g['length_s']:.2f} s); the drives held the drums")  # fmt: skip
    for f in ("run.png", "metrics.json", "truth.csv", "firmware_log.csv", "rig_status.json",
              args.trace):  # fmt: skip
        if f and (out / f).exists():
            print(f"  wrote {out / f}")
    if not m["valid"]:
        for why in m["invalid_because"]:
            sys.stderr.write(f"lta hil: {why}; the metrics are not valid\n")
        return RIG_FAILED_STATUS
    return 0


def run_sim(scenario_path: str, out_dir: Path, *, duration=None, gains=None) -> dict:
    """The rehearsal in one process; ``gains`` as :func:`run_hil`'s (``--params``)."""
    scenario = load_scenario(scenario_path)
    if duration is not None and duration > scenario.duration:
        # the plant's wind is drawn for the scenario's length: longer, it must be longer
        # (shorter runs keep the scenario's draws, and so its trajectory)
        scenario = dataclasses.replace(scenario, duration=float(duration))
    files = param_files(gains)
    check_params(scenario, files)
    out_dir.mkdir(parents=True, exist_ok=True)
    values = read_layers(layered_params(scenario, out_dir, files))
    r = run_in_process(scenario, values, out_dir, duration=duration)
    (out_dir / "firmware_status.json").write_text(json.dumps(r["firmware"], indent=2))
    m = finish(scenario, out_dir, f"in-process closed loop: {scenario_path}")
    m["x_realtime"] = r["x_realtime"]
    write_metrics(out_dir, m)
    return m


def add_parsers(subparsers, sim_parser=None):
    p = subparsers.add_parser("hil", help="the HIL rehearsal: plant and firmware processes on CAN")
    p.add_argument("--scenario", required=True, help="scenario TOML")
    p.add_argument("--out", default="out/hil", help="output directory")
    p.add_argument("--realtime", action="store_true", help="pace to the wall clock")
    p.add_argument(
        "--duration", type=positive_float, default=None, help="s (default: the scenario's)"
    )
    p.add_argument(
        "--can",
        default=None,
        help="socketcan:vcan0 | hub:127.0.0.1:PORT | remote:ws://127.0.0.1:PORT/ | virtual:NAME",
    )
    p.add_argument("--hub", choices=KINDS, default=DEFAULT_KIND,
                   help="the hub to start without --can or vcan0: lta (the relay) or remote "
                   "(python-can-remote, the baseline)")  # fmt: skip
    p.add_argument(
        "--params",
        action="append",
        default=None,
        help=PARAMS_HELP + " (over the scenario's rig.parm; default: design the schedule)",
    )
    p.add_argument("--cmd-latency", type=int, default=0, help="command latency, control periods")
    p.add_argument("--loop-delay-ms", type=float, default=0.0, help="firmware per-loop delay")
    p.add_argument("--trace", default="can_trace.log",
                   help="CAN trace file name in --out: .log (candump), .asc or .blf")  # fmt: skip
    p.add_argument("--gs-script", default=None, help="fly it with `lta gs run SCRIPT` (MAVLink)")
    p.add_argument(
        "--restart-firmware-at",
        type=positive_float,
        default=None,
        help="s simulated: kill the firmware (SIGKILL) and start a new one (--resume)",
    )
    p.set_defaults(func=_hil_handler)
