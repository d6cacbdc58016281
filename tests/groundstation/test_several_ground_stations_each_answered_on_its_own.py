"""Several ground stations at once, each answered on its own: MAVProxy (system 255),
``lta gs watch`` (a process of its own, system 250) and two pymavlink clients (245 and 200)
all send to one listening firmware (``--mavlink udpin:127.0.0.1:PORT``). Every one of them
is sent the telemetry; commands sent by three of them in the same instant are each
acknowledged once, to the sender only (MAVProxy prints every COMMAND_ACK it receives,
whoever it is addressed to); the parameter list goes to who asked for it, the new value of
an accepted set to all of them. WINCH_STATUS carries the vehicle's time.

Real processes over UDP on 127.0.0.1 (:class:`Rig`, MAVProxy as in
``test_mavproxy_drives_the_rehearsal``, ``python -m tools.cli gs watch``).
"""

from __future__ import annotations

import json
import math
import queue
import re
import socket
import subprocess
import sys
import time

import pytest
from gs_rig import RECEIVED_ALL, REPO, Rig, free_udp_port
from test_any_ground_station_accepted_allow_list_and_signing import pump, start_listening
from test_mavproxy_drives_the_rehearsal import MODE_MAP, MavProxy

from groundstation.vehicle import WINCH_COMPONENTS, Vehicle, mavlink

MODE = mavlink.MAV_CMD_DO_SET_MODE
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def expect_pumping(mp: MavProxy, pattern: str, clients: list[Vehicle], timeout: float) -> str:
    """``mp.expect(pattern)`` while the pymavlink clients keep reading (a client left
    unread would lose datagrams once its socket buffer is full)."""
    deadline = time.monotonic() + timeout
    while True:
        pump(clients, lambda: True, 0.05)
        try:
            return mp.expect(pattern, 0.1)
        except AssertionError:
            if time.monotonic() > deadline:
                raise


def later_lines(mp: MavProxy, clients: list[Vehicle], seconds: float) -> list[str]:
    """What MAVProxy prints in the next ``seconds`` (the clients read meanwhile)."""
    out = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        pump(clients, lambda: False, 0.05)
        try:
            while True:
                out.append(mp.lines.get_nowait())
        except queue.Empty:
            pass
    mp.transcript += out
    return out


def collect(v: Vehicle, kind: str) -> list:
    got: list = []
    v.listeners.append(lambda m: m.get_type() == kind and got.append(m))
    return got


def acks_of(got: list) -> list[tuple[int, int, int]]:
    return [(k.command, k.result, k.target_system) for k in got]


@pytest.mark.slow
def test_several_ground_stations_each_answered_on_its_own(tmp_path):
    home = tmp_path / "home"
    (home / ".pymavlink").mkdir(parents=True)
    (home / ".pymavlink" / "custom_mode_map.json").write_text(json.dumps(MODE_MAP))
    rig = Rig(tmp_path / "rig")
    url = start_listening(rig)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # MAVProxy's --out: unread
    sink.bind(("127.0.0.1", free_udp_port()))
    mp = watch = None
    try:
        with Vehicle(url, source_system=245) as a, Vehicle(url, source_system=200) as b:
            ab = [a, b]
            params = {v: collect(v, "PARAM_VALUE") for v in ab}
            acks = {v: collect(v, "COMMAND_ACK") for v in ab}
            for v in ab:
                v.connect(60)
            mp = MavProxy(url, f"udpout:127.0.0.1:{sink.getsockname()[1]}", home, tmp_path)
            expect_pumping(mp, r"Detected vehicle 1:1 on link", ab, 60)
            # MAVProxy fetches every parameter on connect: sent to MAVProxy, not to 245
            # or 200 (reading all the while).
            expect_pumping(mp, RECEIVED_ALL, ab, 90)
            pump(ab, lambda: False, 0.5)
            assert not params[a] and not params[b]

            watch = subprocess.Popen(
                [sys.executable, "-m", "tools.cli", "gs", "watch", "--connect", url,
                 "--source-system", "250", "--rate", "2", "--count", "6"],
                cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            )  # fmt: skip
            assert (r := a.arm()).ok, r

            # Three different commands in the same instant: each answered to its sender.
            acks[a].clear()
            acks[b].clear()
            a.mav.command_long_send(1, 1, MODE, 0, CUSTOM, 2, 0, 0, 0, 0, 0)  # TRACK
            b.mav.command_long_send(
                1, 1, mavlink.MAV_CMD_USER_1, 0, 6.0, math.nan, math.nan, 0, 0, 0, 0
            )  # pitch 6 deg
            mp.send("changealt 156")
            expect_pumping(mp, r"Got COMMAND_ACK: DO_CHANGE_ALTITUDE: ACCEPTED", ab, 30)
            assert pump(ab, lambda: acks[a] and acks[b], 30)
            lines = later_lines(mp, ab, 1.5)  # whatever else would come, comes now
            assert acks_of(acks[a]) == [(MODE, mavlink.MAV_RESULT_ACCEPTED, 245)]
            assert acks_of(acks[b]) == [(mavlink.MAV_CMD_USER_1, mavlink.MAV_RESULT_ACCEPTED, 200)]
            assert not [line for line in lines if "COMMAND_ACK" in line], lines
            assert pump(
                ab,
                lambda: (
                    b.mode == "TRACK"
                    and b.named("TGT_PITCH") == pytest.approx(0.10472, abs=1e-4)  # 200's
                    and b.named("TGT_ALT") == pytest.approx(156.0)  # MAVProxy's
                ),
                10,
            )

            # The same command from all three at once: one ACK each, to each.
            acks[a].clear()
            acks[b].clear()
            for v in ab:
                v.mav.command_long_send(1, 1, MODE, 0, CUSTOM, 1, 0, 0, 0, 0, 0)  # HOLD
            mp.send("mode HOLD")
            expect_pumping(mp, r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", ab, 30)
            assert pump(ab, lambda: acks[a] and acks[b], 30)
            lines = later_lines(mp, ab, 1.5)
            assert acks_of(acks[a]) == [(MODE, mavlink.MAV_RESULT_ACCEPTED, 245)]
            assert acks_of(acks[b]) == [(MODE, mavlink.MAV_RESULT_ACCEPTED, 200)]
            assert not [line for line in lines if "COMMAND_ACK" in line], lines
            assert pump(ab, lambda: a.mode == b.mode == "HOLD", 10)

            # An accepted set is sent to every ground station, whoever set it.
            params[b].clear()
            assert (r := a.param_set("CTL_ALT_RAMP", 0.8)).ok, r
            assert pump(ab, lambda: any(p.param_id == "CTL_ALT_RAMP" for p in params[b]), 10)
            mp.send("param show CTL_ALT_RAMP")
            expect_pumping(mp, r"CTL_ALT_RAMP\s+0\.8", ab, 10)
            params[a].clear()
            mp.send("param set CTL_ATT_RAMP 0.6")

            def seen():
                return [p.param_value for p in params[a] if p.param_id == "CTL_ATT_RAMP"]

            assert pump(ab, seen, 20)
            assert seen()[-1] == pytest.approx(0.6)

            # Everyone is sent the telemetry; WINCH_STATUS carries the vehicle's time. The
            # wait is for ATTITUDE too: it is streamed at its own rate, and under -n 2 the
            # winch messages can all arrive before the next one does.
            for v in ab:
                v.tm.latest.clear()

                def telemetry(v=v):
                    winches = all(v.tm.get("WINCH_STATUS", c) for c in WINCH_COMPONENTS)
                    return winches and v.tm.get("ATTITUDE") is not None

                assert pump(ab, telemetry, 20)
                for c in WINCH_COMPONENTS:
                    t_s = v.tm.get("WINCH_STATUS", c).time_usec * 1e-6
                    assert v.vehicle_s - 1.0 <= t_s <= v.vehicle_s + 0.6, (t_s, v.vehicle_s)
            out, _ = watch.communicate(timeout=90)
            assert watch.returncode == 0 and out.count("mode ") == 6, out
            assert (r := a.disarm()).ok, r
        mp.send("disarm")  # 255 is still answered with the others gone
        mp.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ", 30)
        status = rig.stop()
    finally:
        if watch is not None and watch.poll() is None:
            watch.kill()
            watch.wait()
        if mp is not None:
            mp.close()
        sink.close()
        rig.stop()
    link = status["mavlink"]
    assert link["ground_stations"] == [200, 245, 250, 255]
    assert link["handler_errors"] == 0 and not link["not_a_gcs"] and not link["not_allowed"]
    assert re.fullmatch(r"127\.0\.0\.1:\d+", link["peers"][0])
