"""A control period's frames drained at once go through one generated path
(``FlightController.on_frames``: the run checked and decoded by one codec call, then each
frame's block) and leave the firmware exactly as ``on_frame`` of each frame in turn does,
in every branch of a frame's path: a sensor frame in range with new bytes, one out of its
DBC range, one whose bytes stand still (the freeze check), and frames after the sync in
the same run. A twin controller fed every run frame by frame ends with the same estimate,
commands, counters and events, and the runs did take the generated path.

Scenario ``tests/data/short.toml`` (8 s, noise on), 3 s of it.
"""

import random

import numpy as np
import pytest
from rig_files import DATA

from firmware.can.database import CanCodec
from firmware.flight_controller import FlightController
from firmware.parameters import read_parm
from plant_sim.scenario import load_scenario
from tools.rig.closed_loop import firmware_params, mission_of, run_in_process
from tools.rig.inproc_bus import Frame, InProcessBus

SHORT = DATA / "short.toml"


@pytest.fixture(scope="module")
def values(rig_params):
    gains, rig = rig_params(SHORT)
    return {**read_parm(gains), **read_parm(rig)}


def test_runs_take_each_branch_of_the_frame_path_as_frame_by_frame(values, tmp_path):
    sc = load_scenario(SHORT)
    codec = CanCodec(frame_type=Frame)
    rng = random.Random(14)
    twin_bus = InProcessBus(f"frame-runs-twin-{id(tmp_path)}")  # no peer: what it sends is lost
    twin = FlightController(
        firmware_params(values, sc.control_rate), twin_bus, codec=codec,
        mission=mission_of(sc), autostart=True,
    )  # fmt: skip
    seen: dict = {}
    runs = []

    def attach(fc):
        batch = fc.on_frames

        def both(frames):
            runs.append(tuple(m.arbitration_id for m in frames))
            for m in frames:
                if m.arbitration_id in (att.frame_id, pos.frame_id):
                    seen[m.arbitration_id] = m
            batch(frames)
            for m in frames:
                twin.on_frame(m)
            assert (twin.commands == fc.commands).all()
            assert (twin.est.x == fc.est.x).all()

        fc.on_frames = both
        attach.fc = fc

    att, pos = codec.compiled["IMU_Attitude"], codec.compiled["GNSS_Position"]

    def on_period(k, bus):
        # after the period's sync, in the same run: frames the paths must sort out
        if k % 5 == 1:  # a roll code beyond the DBC's +-180 deg: out of range
            bus.send(Frame(att.frame_id, False, att.length, bytes([0xFF, 0x7F]) + bytes(4)))
        if k % 3 == 2 and pos.frame_id in seen:  # the last position's bytes again: frozen
            last = seen[pos.frame_id]
            bus.send(Frame(pos.frame_id, False, pos.length, bytes(last.data)))
        if k % 7 == 3:  # a fresh attitude in range, after the sync
            roll, pitch, yaw = (rng.uniform(-5, 5) for _ in range(3))
            bus.send(codec.frame(att, roll, pitch, yaw))
        while bus.recv(0) is not None:
            pass

    run_in_process(sc, values, None, attach=attach, on_period=on_period, duration=3.0)
    fc = attach.fc
    decoders = fc._run_decoders
    # every kind of run was decoded by a generated path (all its ids are known)
    assert len(set(runs)) >= 4 and all(decoders.get(r) for r in set(runs))
    assert np.array_equal(twin.est.x, fc.est.x) and np.array_equal(twin.commands, fc.commands)
    a, b = fc.status(), twin.status()
    for s in (a, b):
        s.pop("scheduler")
    assert a == b
    assert a["out_of_range"] > 0 and fc.counters.frames > 300 * 14
    assert fc.sensor_why == twin.sensor_why and fc._last_bytes == twin._last_bytes
    twin.close()
    twin_bus.shutdown()
