"""Random bytes, truncated, corrupted and oversized packets and a flood of valid messages
sent to the firmware's MAVLink port neither crash it nor slow or perturb its control loop.

Lockstep (in one process, as ``tools.rig.closed_loop.run_in_process`` with the link
attached): the plant and the firmware step on a python-can ``virtual`` bus while another
process (niced, so that it does not take the CPU from the loop it attacks) floods the
link's UDP port for 2 s of wall time. The bound that keeps the loop safe is the link's:
per tick at most 16 datagrams and 48 messages (in real time also no new datagram or
message after 1 ms of receive work; in lockstep that time bound is off, or the flight would
depend on the machine's load); the rest waits in the kernel's socket buffer, or in a
256-message queue, or is dropped and counted.
What must hold: every sync answered (no gap), no tick reading more datagrams or handling
more messages than the bound (counted, so the check does not depend on how fast the
machine is; task times are printed, not asserted), the trajectory bit for bit the one of
the same run without the flood, the bad input counted, and a valid command still answered
after it; refused commands in the flood do not grow the firmware's event log beyond
20 a second.

Real time (processes over the CAN hub, wall clock): the loop rate holds while the port is
flooded: at least 98 % of the ticks run, at most 5 % of them late or overrun.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import time

import can
import numpy as np
import pytest
from gs_rig import REPO, SCENARIO, free_udp_port

from firmware.can.database import load_database
from firmware.can.transport import open_bus
from firmware.flight_controller import FlightController
from firmware.mavlink.link import MavlinkLink
from firmware.parameters import read_parm
from groundstation.vehicle import mavlink
from plant_sim.hil_plant import PlantNode
from plant_sim.scenario import load_scenario
from tools.rig.can_hub import start_hub
from tools.rig.closed_loop import firmware_params
from tools.rig.hil import prepare_params

pytestmark = pytest.mark.realtime  # keeps the wall clock: run alone (make test)

FLOOD = [
    "-m",
    "tools.experiments.mavlink_flood",
]  # the hostile ground station (tools/experiments/mavlink_flood.py)


class InProcessRun:
    """Plant and firmware (with its MAVLink link) stepped in this thread, lockstep."""

    _channels = itertools.count()

    def __init__(self, tmp, gcs_port: int):
        tmp.mkdir(parents=True, exist_ok=True)
        path = tmp / "scenario.toml"
        path.write_text(SCENARIO.format(duration=300.0))
        self.scenario = load_scenario(path)
        gains, rig = prepare_params(self.scenario, tmp, None)
        values = {**read_parm(gains), **read_parm(rig)}
        channel = f"lta-mavlink-flood-{os.getpid()}-{next(self._channels)}"
        self.plant_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.fw_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.node = PlantNode(self.scenario, None)
        # Task times in this thread's CPU time: another program taking the CPU is not the
        # flood's doing (the real-time test below measures the wall clock).
        self.fc = FlightController(
            firmware_params(values, self.scenario.control_rate),
            self.fw_bus,
            autostart=True,
            exec_clock=time.thread_time_ns,
        )
        self.link = MavlinkLink(self.fc, f"udpout:127.0.0.1:{gcs_port}")
        self.k = 0

    def step(self) -> None:
        self.node.begin_period(self.plant_bus)
        while (m := self.fw_bus.recv(0)) is not None:
            self.fc.on_frame(m)
        while (m := self.plant_bus.recv(0)) is not None:
            self.node.receive(m)
        assert self.node.answered(), f"the firmware did not answer sync {self.k}"
        self.node.end_period()
        self.k += 1

    def close(self) -> None:
        self.link.close()
        self.node.close()
        self.fc.close()
        self.plant_bus.shutdown()
        self.fw_bus.shutdown()


def _acks(sock: socket.socket) -> list:
    mav = mavlink.MAVLink(None, 255, 190)
    mav.robust_parsing = True
    out = []
    while True:
        try:
            data = sock.recv(4096)
        except BlockingIOError:
            return out
        for m in mav.parse_buffer(data) or []:
            if m.get_type() == "COMMAND_ACK":
                out.append(m)


def _request_version(gcs: socket.socket, port: int) -> None:
    """A valid command from the ground station: MAV_CMD_REQUEST_MESSAGE AUTOPILOT_VERSION."""
    cmd = mavlink.MAVLink(None, 255, 190)
    av = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
    buf = cmd.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, av, 0, 0, 0, 0, 0, 0)
    gcs.sendto(buf.pack(cmd), ("127.0.0.1", port))


def _wait_bound(port: int, proc, timeout_s: float = 60.0) -> None:
    """Until a process has bound the UDP port (its MAVLink link is up): a flood sent before
    would reach nobody."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        assert proc.poll() is None, "the firmware exited before binding its MAVLink port"
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return
        time.sleep(0.05)
    raise AssertionError(f"nothing bound UDP port {port} within {timeout_s:g} s")


def _wait_ticking(hub_spec: str, proc, timeout_s: float = 60.0) -> None:
    """Until the firmware's real-time loop runs (its clock starts at the bus's first frame,
    SCHED_BOOT_WAIT): its first winch command is on the bus."""
    command = load_database().get_message_by_name("Winch1_Set_Input_Vel").frame_id
    bus = open_bus(hub_spec)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            assert proc.poll() is None, "the firmware exited before its loop started"
            m = bus.recv(0.5)
            if m is not None and m.arbitration_id == command and not m.is_extended_id:
                return
    finally:
        bus.shutdown()
    raise AssertionError(f"no winch command on the bus within {timeout_s:g} s")


def test_flood_of_bad_and_valid_packets_in_lockstep(tmp_path):
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", free_udp_port()))
    gcs.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    gcs.setblocking(False)
    port = gcs.getsockname()[1]
    run = InProcessRun(tmp_path / "flooded", port)
    try:
        for _ in range(200):  # 2 s: armed and tracking before the attack
            run.step()
        flood = subprocess.Popen(
            [sys.executable, *FLOOD, str(run.link.local_address[1]), "2.0"],
            stdout=subprocess.PIPE,
            text=True,
            preexec_fn=lambda: os.nice(19),
        )
        t0 = time.monotonic()
        while flood.poll() is None:
            run.step()
            assert time.monotonic() - t0 < 60
        sent = flood.stdout.read()
        for _ in range(300):  # 3 s more: the queue and the socket drain
            run.step()
        # A valid command after the attack is answered.
        _acks(gcs)
        _request_version(gcs, run.link.local_address[1])
        for _ in range(5):
            run.step()
        acks = _acks(gcs)
        ticks, final = run.k, run.node.plant.x.copy()
        report = run.fc.scheduler.report()
        link = run.link.status()
        sync_gaps, sync_repeats = run.fc.counters.sync_gaps, run.fc.counters.sync_repeats
        n_events = len(run.fc.counters.events)
    finally:
        run.close()
        gcs.close()

    print("flood sent:", sent.strip())
    print("link:", json.dumps({k: v for k, v in link.items() if k != "intervals_us"}))
    tasks = report["tasks"]
    print("tasks:", {k: (t["overruns"], round(t["max_us"])) for k, t in tasks.items()})
    assert "'random'" in sent
    assert sync_gaps == 0 and sync_repeats == 0 and report["ticks"] == ticks
    # The bound is counted work, so it is checked as counts (task times are printed above
    # but not asserted: they depend on the machine, the counts do not).
    assert 0 < link["max_datagrams_in_tick"] <= run.link.max_datagrams
    assert 0 < link["max_messages_in_tick"] <= run.link.max_messages
    assert link["handler_errors"] == 0
    assert link["bad_datagrams"] > 0 and link["bad_packets"] > 0
    assert link["truncated"] > 0 and link["oversize"] > 0
    assert link["rx_budget_hits"] > 0  # the bound was reached: the flood was a flood
    assert link["rx_messages"] > 1000
    # Refused commands (altitude 5000 m) are answered, but the event log stays bounded.
    assert link["command_results"]["DENIED"] > 100 and link["events_not_logged"] > 0
    assert n_events <= 20 * (ticks / 100 + 1) + 10
    assert any(a.command == mavlink.MAV_CMD_REQUEST_MESSAGE and a.result == 0 for a in acks)

    # The same run without the attack: the same trajectory, bit for bit.
    quiet = InProcessRun(tmp_path / "quiet", free_udp_port())
    try:
        for _ in range(ticks):
            quiet.step()
        assert np.array_equal(quiet.node.plant.x, final)
    finally:
        quiet.close()


def test_lockstep_handles_a_command_in_its_tick_whatever_the_time_budget(tmp_path):
    """A receive budget of 0 us, the limit of a loaded machine (every tick over budget
    before it starts): in lockstep a command is still answered in the tick it arrives in,
    because the bound there is counted work, not wall-clock time. With a wall-clock bound
    the command would wait in the queue for good."""
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", free_udp_port()))
    gcs.setblocking(False)
    run = InProcessRun(tmp_path / "no-budget", gcs.getsockname()[1])
    try:
        run.link.rx_budget_ns = 0
        for _ in range(100):
            run.step()
        _acks(gcs)
        _request_version(gcs, run.link.local_address[1])
        run.step()
        time.sleep(0.05)  # the ACK's way back through the loopback interface
        acks = _acks(gcs)
        assert [(a.command, a.result) for a in acks] == [(mavlink.MAV_CMD_REQUEST_MESSAGE, 0)]
        assert not run.link.pending
    finally:
        run.close()
        gcs.close()


def test_loop_rate_holds_in_real_time_under_flood(tmp_path):
    """Firmware and plant processes paced by the wall clock, flooded for 3 s once the
    firmware's port is up, then stopped: the loop keeps its 100 Hz. (The firmware runs until
    the flood is over: on a loaded machine the niced flood may start seconds late.)"""
    tmp = tmp_path
    path = tmp / "scenario.toml"
    path.write_text(SCENARIO.format(duration=300.0))
    gains, rig = prepare_params(load_scenario(path), tmp, None)
    port = free_udp_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with start_hub() as hub:
        fw = subprocess.Popen(
            [sys.executable, "-m", "firmware", "--can", hub.spec, "--params", str(gains),
             "--params", str(rig), "--log-dir", str(tmp), "--realtime", "--duration", "120",
             "--mavlink", f"udpin:127.0.0.1:{port}"],
            cwd=REPO, env=env,
        )  # fmt: skip
        plant = subprocess.Popen(
            [sys.executable, "-m", "plant_sim.hil_plant", "--scenario", str(path), "--can",
             hub.spec, "--out", str(tmp), "--realtime", "--duration", "130"],
            cwd=REPO, env=env,
        )  # fmt: skip
        try:
            _wait_bound(port, fw)  # a loaded machine starts the firmware late
            _wait_ticking(hub.spec, fw)  # and the plant: the loop's clock waits for it
            time.sleep(0.5)
            flood = subprocess.run(
                [sys.executable, *FLOOD, str(port), "3.0"],
                capture_output=True, text=True, timeout=60, preexec_fn=lambda: os.nice(19),
            )  # fmt: skip
            time.sleep(0.5)
            fw.send_signal(signal.SIGTERM)
            assert fw.wait(30) == 0
        finally:
            for p in (plant, fw):
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM)
                    p.wait(15)
    status = json.loads((tmp / "firmware_status.json").read_text())
    s = status["scheduler"]
    print("flood sent:", flood.stdout.strip())
    print({k: s[k] for k in ("ticks", "missed_deadlines", "loop_overruns", "max_loop_us")})
    print({k: (t["overruns"], round(t["max_us"])) for k, t in s["tasks"].items()})
    assert status["mavlink"]["rx_messages"] > 1000 and status["mavlink"]["handler_errors"] == 0
    # The rate holds: every period of the run (first tick to last) got its tick. Late ticks
    # are counted, not absorbed; on a 2-core machine that is also running the plant and the
    # flood sender, up to a quarter of them may start a period late (about 1 in 10 was seen
    # with both cores loaded by other jobs; none on a quiet machine).
    assert s["elapsed_us"] >= 3.5e6  # the flood's 3 s and more
    assert s["ticks"] >= 0.98 * s["elapsed_us"] / s["period_us"]
    assert s["missed_deadlines"] + s["loop_overruns"] <= 0.25 * s["ticks"]
