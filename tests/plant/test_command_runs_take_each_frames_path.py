"""The plant's run of a period's commands (``PlantNode.receive_frames``: three winch
Set_Input_Vel decoded by one generated call) does what :meth:`PlantNode.receive` does to
each frame in turn: the same commands queued (value, node, period), the same answers, the
same counts of received and stale answers; over runs in the firmware's order, in other
orders, with a node twice, with answers still owed for re-sent syncs, and runs that are
not three Set_Input_Vel (a junk frame, a wrong length, a turntable command, two frames),
which go frame by frame."""

from __future__ import annotations

import numpy as np
from rig_files import DATA

from firmware.can.database import CanCodec
from plant_sim.hil_plant import PlantNode
from plant_sim.scenario import load_scenario
from tools.rig.inproc_bus import Frame


def _state(node: PlantNode) -> tuple:
    return (
        list(node.plant.pending), dict(node.received), dict(node.stale), node.stale_commands,
        set(node.answered_nodes),
    )  # fmt: skip


def test_command_runs_match_frame_by_frame():
    sc = load_scenario(DATA / "short.toml")
    by_run, by_frame = PlantNode(sc, None), PlantNode(sc, None)
    fw = CanCodec(frame_type=Frame)
    rng = np.random.default_rng(7)

    def vel(n, v):
        return fw.encode(f"Winch{n}_Set_Input_Vel", {"Input_Vel": v, "Input_Torque_FF": 0.0})

    runs_taken = 0
    for k in range(60):
        values = rng.uniform(-30.0, 30.0, 3)
        order = [1, 2, 3]
        if k % 4 == 1:
            order = [3, 1, 2]
        elif k % 4 == 2:
            order = [2, 2, 1]
        frames = [vel(n, float(values[i])) for i, n in enumerate(order)]
        if k % 7 == 3:  # not a run of three Set_Input_Vel
            frames = [frames[0], Frame(0x7F0, False, 2, b"\x01\x02"), frames[2]]
        elif k % 7 == 5:
            frames = [frames[0], Frame(frames[1].arbitration_id, False, 4, b"\0\0\0\0"), frames[2]]
        elif k % 7 == 6:
            frames = frames[:2]
        elif k % 9 == 4:
            tt = fw.encode("Turntable_Set_Input_Vel", {"Input_Vel": 1.0, "Input_Torque_FF": 0.0})
            frames = [frames[0], tt, frames[2]]
        if k % 5 == 2:  # answers owed for copies of an earlier sync
            for node in (by_run, by_frame):
                node.stale[order[0]] += 1
        for node in (by_run, by_frame):
            node.answered_nodes = set()
        by_run.receive_frames(frames)
        for m in frames:
            by_frame.receive(m)
        assert _state(by_run) == _state(by_frame), f"run {k}"
        runs_taken += bool(by_run._vel_runs.get(tuple(f.arbitration_id for f in frames)))
        for node in (by_run, by_frame):
            node.plant.k += 1
    assert runs_taken > 20  # the generated path was taken, not only the fallback
    assert by_run.stale_commands > 0
    # the values queued are cantools' decoding of the frames' Input_Vel (a float32)
    db = by_run.codec.db
    sent = [vel(n, 1.0 + 0.1 * n) for n in (3, 1, 2)]
    by_run.plant.pending.clear()
    by_run.stale = {1: 0, 2: 0, 3: 0}
    by_run.receive_frames(sent)
    want = [db.decode_message(m.arbitration_id, m.data)["Input_Vel"] for m in sent]
    assert [v for _, _, v in by_run.plant.pending] == want
    assert [n for _, n, _ in by_run.plant.pending] == [3, 1, 2]
