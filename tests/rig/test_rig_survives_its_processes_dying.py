"""A process of a real multi-process rehearsal dies (SIGKILL) or is restarted: the launcher
says which one, how and when (``rig_status.json``, stderr), marks the metrics not valid,
stops the rest and exits with status 3, leaving nothing running and its files kept; the
survivors say what they saw (the firmware's "CAN bus silent" failsafe, a lost bus on both
sides of a killed hub, the ground link's failsafe); a firmware restarted in flight starts
disarmed while the stopped drives hold the shroud, or re-arms where the parameter file the
old process wrote allows it. Scenario ``tests/data/short.toml``, cut to a few seconds."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rig_files import DATA, REPO

from firmware.can.transport import vcan0_available
from tools.rig.hil import RESTART_DIR, RIG_FAILED_STATUS, run_hil

SHORT = DATA / "short.toml"


@pytest.fixture(scope="module")
def params(rig_params):
    return rig_params(SHORT)


def start_hil(out: Path, gains: Path, *args: str) -> subprocess.Popen:
    """``lta hil`` on the short scenario as a process (its output in out/../NAME.txt)."""
    log = (out.parent / f"{out.name}.txt").open("w")
    cmd = [sys.executable, "-m", "tools.cli", "hil", "--scenario", str(SHORT), "--out",
           str(out), "--params", str(gains), "--trace", "can_trace.log", *args]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen(cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)


def wait_for(what, timeout: float = 90.0, step: float = 0.1):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = what()
        if v:
            return v
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout} s")


def rig_status(out: Path) -> dict | None:
    try:
        return json.loads((out / "rig_status.json").read_text())
    except (OSError, ValueError):
        return None


def pid_of(out: Path, name: str) -> int | None:
    s = rig_status(out)
    for p in (s or {}).get("processes", []):
        if p["name"] == name:
            return p["pid"]
    return None


def log_time(path: Path) -> float:
    """The last complete row's time in a CSV log flushed once a simulated second."""
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return -1.0
    rows = [ln for ln in lines[1:] if ln.count(",") == lines[0].count(",")]
    return float(rows[-1].split(",")[0]) if rows else -1.0


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie child of a launcher that has exited is reaped by init: count it as gone
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def kill_and_finish(out: Path, launcher: subprocess.Popen, name: str, after_s: float) -> dict:
    """SIGKILL process ``name`` once the firmware's log reaches ``after_s`` simulated s;
    returns the rig status after the launcher's exit (asserting its report)."""
    wait_for(lambda: log_time(out / "firmware_log.csv") >= after_s)
    pid = pid_of(out, name)
    os.kill(pid, signal.SIGKILL)
    rc = launcher.wait(timeout=90)
    text = (out.parent / f"{out.name}.txt").read_text()
    assert rc == RIG_FAILED_STATUS, text
    assert "Traceback" not in text, text
    status = rig_status(out)
    lost = status["lost"][0]
    assert lost["name"] == name and lost["how"] == "signal SIGKILL", status["lost"]
    assert lost["ended_sim_s"] >= after_s and lost["ended_wall_s"] > 0
    assert f"the {name} process (pid {pid}) ended before the run: signal SIGKILL" in text
    assert not status["valid"] and status["exit_status"] == RIG_FAILED_STATUS
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["valid"] is False and name in metrics["invalid_because"][0]
    for p in status["processes"]:  # nothing is left running
        assert not alive(p["pid"]), p
        assert p["how"] != "running", p
    assert (out / "truth.csv").stat().st_size > 0 and (out / "can_trace.log").stat().st_size > 0
    return status


def test_firmware_killed_is_reported_and_everything_stopped(params, tmp_path):
    gains, _ = params
    out = tmp_path / "fw"
    launcher = start_hil(out, gains, "--duration", "6")
    kill_and_finish(out, launcher, "firmware", 1.0)
    # the plant was stopped cleanly and wrote its record: no commands since the kill
    summary = json.loads((out / "plant_summary.json").read_text())
    assert summary["sim_seconds"] < 6.0


def test_plant_killed_firmware_sees_the_silent_bus(params, tmp_path):
    gains, _ = params
    out = tmp_path / "plant"
    launcher = start_hil(out, gains, "--duration", "6")
    kill_and_finish(out, launcher, "plant", 1.0)
    fw = json.loads((out / "firmware_status.json").read_text())
    history = fw["failsafes"]["history"]["CAN bus silent"]
    assert "wall time" in history[0][2], history
    texts = [e[2] for e in fw["events"] if e[1] == "critical"]
    assert any(t.startswith("failsafe: CAN bus silent: no frame for") for t in texts), texts
    silent_s = float(history[0][2].split("for ")[1].split(" s")[0])
    assert silent_s <= 0.3 + 0.1  # FS_BUS_TMO, and the wait of one bus read


def test_hub_killed_both_sides_report_a_lost_bus(params, tmp_path):
    gains, _ = params
    out = tmp_path / "hub"
    if vcan0_available():
        pytest.skip("vcan0 is the transport here: no hub")
    launcher = start_hil(out, gains, "--duration", "6")
    status = kill_and_finish(out, launcher, "hub", 1.0)
    fw = json.loads((out / "firmware_status.json").read_text())
    plant = json.loads((out / "plant_summary.json").read_text())
    assert "bus_lost" in fw and "bus_lost" in plant, (fw.get("bus_lost"), plant.get("bus_lost"))
    assert any(e[2].startswith("CAN bus lost") for e in fw["events"])
    # both ended on their own with their "bus lost" status, after the hub
    by_name = {p["name"]: p for p in status["processes"]}
    assert by_name["firmware"]["returncode"] == 3 and by_name["plant"]["returncode"] == 3


def test_firmware_restart_in_flight_starts_disarmed_and_the_drives_hold(params, tmp_path):
    gains, _ = params
    t0 = time.monotonic()
    # 8 s: the gap lasts as long in vehicle time as the new firmware takes to start in
    # wall time (the plant keeps its clock), 1-4 s more on a busy machine since the
    # firmware loads its compiled kernels; 4 s left no row after it under load.
    m = run_hil(str(SHORT), tmp_path, duration=8.0, gains=str(gains), trace=None,
                restart_firmware_at=1.5)  # fmt: skip
    wall = time.monotonic() - t0
    assert m["valid"], m
    status = rig_status(tmp_path)
    (r,) = status["restarts"]
    assert r["killed_sim_s"] >= 1.5
    killed = next(p for p in status["processes"] if p["name"] == "firmware (killed)")
    assert killed["how"] == "signal SIGKILL"
    gap = m["firmware_gap"]
    assert gap["start_s"] == pytest.approx(r["killed_sim_s"], abs=0.2)
    assert gap["length_s"] > 0.2, gap  # longer than the drives' watchdog
    assert gap["watchdog_stops_s"] and gap["winch_speed_max_held_m_s"] == 0.0, gap
    assert gap["altitude_change_m"] < 1.0, gap  # the shroud held by the stopped drives
    summary = json.loads((tmp_path / "plant_summary.json").read_text())
    dog = [e for e in summary["drive_events"] if e["kind"] == "watchdog"]
    assert sorted(e["winch"] for e in dog) == [1, 2, 3]
    assert all(gap["start_s"] <= e["t_s"] <= gap["start_s"] + 0.3 for e in dog), dog
    states = [e for e in summary["drive_events"] if e["kind"] == "state"]
    assert any("CLOSED_LOOP_CONTROL -> IDLE" in e["detail"] for e in states)
    new = json.loads((tmp_path / RESTART_DIR / "firmware_status.json").read_text())
    assert new["resumed"] and not new["armed"] and new["mode"] == "STANDBY"
    said = [e[2] for e in new["events"] if e[2].startswith("restarted in flight")]
    assert said and "disarmed: arm to resume" in said[0] and "error 0x800" in said[0], said
    # no winch moved after the gap: the drives stayed IDLE, commands in force zero
    truth = (tmp_path / "truth.csv").read_text().splitlines()
    after = [row.split(",") for row in truth[1:] if float(row.split(",")[0]) > gap["end_s"]]
    assert after and all(float(v) == 0.0 for row in after for v in row[-4:-1])
    assert (tmp_path / "run.png").exists()
    print(f"restart rehearsal: gap {gap['length_s']:.2f} s, wall {wall:.1f} s")


RESUME_SCRIPT = """
[session]
end = 3.5

[[step]]
at = 0.3
do = "param_set"
name = "FS_RESTART_ARM"
value = 1

[[step]]
at = 0.5
do = "arm"

[[step]]
at = 0.8
do = "mode"
mode = "HOLD"
"""


def test_restart_reads_the_param_file_of_the_old_process_and_resumes(params, tmp_path):
    gains, _ = params
    script = tmp_path / "resume.toml"
    script.write_text(RESUME_SCRIPT)
    # the scenario's whole 8 s: the plant runs free in real time while the new process
    # starts, and with 5 s a kill the monitor saw late (3.9 s, under make test's load) left
    # the run ending before the new firmware had heard a frame
    m = run_hil(str(SHORT), tmp_path / "out", duration=8.0, gains=str(gains), trace=None,
                gs_script=str(script), restart_firmware_at=2.0)  # fmt: skip
    out = tmp_path / "out"
    assert "FS_RESTART_ARM 1" in (out / "gcs.parm").read_text()  # written by the old process
    new = json.loads((out / RESTART_DIR / "firmware_status.json").read_text())
    assert new["resumed"] and new["param_file_overrides"] >= 1
    assert new["armed"] and new["mode"] == "HOLD", new["events"]
    said = [e[2] for e in new["events"] if e[2].startswith("restarted in flight")]
    assert said and "FS_RESTART_ARM 1: arming, HOLD" in said[0], said
    assert m["firmware_gap"]["length_s"] > 0.2


MANUAL_SCRIPT = """
[session]
end = 60.0

[[step]]
at = 0.5
do = "arm"

[[step]]
at = 0.8
do = "mode"
mode = "MANUAL"

[[step]]
at = 1.0
do = "winch"
winch = 1
rate = 0.1
"""


def test_ground_station_killed_during_manual_link_loss_failsafe(params, tmp_path):
    gains, _ = params
    script = tmp_path / "manual.toml"
    script.write_text(MANUAL_SCRIPT)
    fast = tmp_path / "gcs_tmo.parm"
    fast.write_text("FS_GCS_TMO 1.0\n")  # a layer over the gains: a short watchdog
    out = tmp_path / "out"
    # The whole scenario (8 s): FS_GCS_TMO must pass after the kill, which lands late in
    # vehicle time (lockstep runs several times faster than the wall clock polled here).
    launcher = start_hil(out, gains, "--params", str(fast), "--gs-script", str(script),
                         "--duration", "8")  # fmt: skip
    wait_for(lambda: log_time(out / "firmware_log.csv") >= 2.0)
    rows = (out / "firmware_log.csv").read_text().splitlines()
    assert any(r.split(",")[1] == "3" for r in rows[1:-1]), "never in MANUAL"
    os.kill(pid_of(out, "ground station"), signal.SIGKILL)
    rc = launcher.wait(timeout=90)
    text = (out.parent / "out.txt").read_text()
    assert rc == RIG_FAILED_STATUS, text
    assert "the ground station process" in text and "the run goes on" in text, text
    status = rig_status(out)
    assert [e["name"] for e in status["lost"]] == ["ground station"]
    plant = next(p for p in status["processes"] if p["name"] == "plant")
    assert plant["returncode"] == 0  # the run went to its end
    fw = json.loads((out / "firmware_status.json").read_text())
    lost = [e for e in fw["events"] if e[2].startswith("GCS link lost")]
    assert lost and lost[0][1] == "critical", fw["events"]
    assert fw["mode"] == "HOLD"
    for p in status["processes"]:
        assert not alive(p["pid"]), p
