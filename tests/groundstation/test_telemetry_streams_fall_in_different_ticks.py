"""The telemetry streams start one tick apart, so no two of them are sent in the same tick
(at once, the whole-second tick's nine cost about 1 ms of CPU and overran mavlink_tx's
2 ms budget in real time), and each keeps its default interval. Real MAVLink over UDP on
127.0.0.1, in lockstep: every message is stamped with the tick it was received after."""

from __future__ import annotations

import collections
import socket

from rig_files import DATA, session_params

from firmware.mavlink.link import MavlinkLink
from firmware.mavlink.telemetry import DEFAULT_INTERVALS_US
from firmware.parameters import read_parm
from groundstation.vehicle import mavlink
from plant_sim.scenario import load_scenario, write_scenario
from tools.experiments.fault_table import BASE
from tools.rig.closed_loop import run_in_process
from tools.rig.hil import prepare_params

STREAMED = {
    mavlink.mavlink_map[mid].msgname: iv for mid, iv in DEFAULT_INTERVALS_US.items() if iv > 0
}


def test_streams_are_sent_in_different_ticks_at_their_intervals(tmp_path_factory, tmp_path):
    path = tmp_path / "scenario.toml"
    write_scenario(path, {**BASE, "run": {**BASE["run"], "duration": 12.0}, "faults": []})
    sc = load_scenario(path)
    gains, _ = session_params(tmp_path_factory, DATA / "quantised_steps.toml")
    _, rig = prepare_params(sc, tmp_path, str(gains))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    mav = mavlink.MAVLink(None, 255, 190)
    ticks = collections.defaultdict(set)  # tick -> the streams sent in it
    sends = collections.defaultdict(list)  # stream -> the ticks it was sent in

    def attach(fc):
        MavlinkLink(fc, f"udpout:127.0.0.1:{sock.getsockname()[1]}")

    def on_period(k, _bus):
        # what period k's tick sent is in the socket once period k + 1 begins
        while True:
            try:
                data = sock.recv(65536)
            except OSError:
                break
            for m in mav.parse_buffer(data) or []:
                kind = m.get_type()
                if kind in STREAMED and k - 1 not in sends[kind]:  # WINCH_STATUS: 3 a tick
                    ticks[k - 1].add(kind)
                    sends[kind].append(k - 1)

    run_in_process(sc, {**read_parm(gains), **read_parm(rig)}, None, attach=attach,
                   on_period=on_period, tap_bus=False)  # fmt: skip
    sock.close()
    assert set(sends) == set(STREAMED)  # every stream was heard
    crowded = {k: sorted(kinds) for k, kinds in ticks.items() if len(kinds) > 1}
    assert not crowded, f"streams sent in the same tick: {dict(list(crowded.items())[:3])}"
    period_us = 1e6 / sc.control_rate
    for kind, at in sends.items():
        gaps = {round((b - a) * period_us) for a, b in zip(at[:-1], at[1:], strict=True)}
        assert gaps == {STREAMED[kind]} or len(at) == 1, (kind, gaps)
