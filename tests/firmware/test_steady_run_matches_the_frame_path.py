"""The compiled steady run (``firmware/frame_kernel.py``, the first statements of
``FlightController``'s generated run path) leaves the firmware exactly as the run path in
Python does (``steady_runs`` False: each frame's block, the handlers), and decodes every
DBC message as its generated ``unpack`` (itself held to cantools).

Two controllers take the same recorded runs of a flight (``tests/data/short.toml``, 6 s),
one with the compiled steady run and one without; the runs are spoilt here and there in
every way the kernel must refuse or the short branch must still take: a load cell's bytes
repeated (new enough, then frozen past FS_FRZ_TMO), an encoder's NaN and an infinite
turntable speed (the handlers' rejection), an attitude out of its DBC range, random
payloads, a frame missing, the sync in a run of its own (the state before the tick
compared). After every run the estimator, the commands, the freeze
check's records, the failsafes' frame records and the counters are the same, bit for bit,
and most runs did take the compiled path.
"""

import math
import random
import struct

import numpy as np
from rig_files import DATA, record_frame_runs, twin_controllers

from firmware import flight_controller
from firmware.can.database import CanCodec
from firmware.frame_kernel import SteadyRunLayout
from plant_sim.scenario import load_scenario
from tools.rig.inproc_bus import Frame

SHORT = DATA / "short.toml"


def _bits(values):
    """Values as comparable bits (a NaN equal to itself, -0.0 apart from 0.0)."""
    return [struct.pack("<d", float(v)) for v in values]


def test_kernel_decodes_every_message_as_its_unpack():
    codec = CanCodec(frame_type=Frame)
    rng = random.Random(3)
    for mc in codec.compiled.values():
        if mc.length > 8 or any(n > 53 for n in _int_lengths(mc)):
            continue
        for checked in ((), {mc.name}):
            layout = SteadyRunLayout([mc], checked, {})
            for _ in range(300):
                data = bytes(rng.getrandbits(8) for _ in range(mc.length))
                want = mc.unpack(data)
                inputs, tensions = np.zeros(4), np.zeros(3)
                steady = layout.run(data, inputs, tensions)
                assert _bits(layout.out) == _bits(want), (mc.name, data.hex())
                finite = all(math.isfinite(v) for v in want)
                assert steady == (finite and (not checked or mc.in_range_values(*want)))
                assert not inputs.any() and not tensions.any()  # no store asked for


def _int_lengths(mc):
    return [s.length for s in mc.message.signals if not s.conversion.is_float]


def test_kernel_stores_only_a_steady_run():
    codec = CanCodec(frame_type=Frame)
    att, enc = codec.compiled["IMU_Attitude"], codec.compiled["Winch2_Get_Encoder_Estimates"]
    d2r = math.pi / 180.0
    layout = SteadyRunLayout(
        [att, enc], {"IMU_Attitude"},
        {"IMU_Attitude": [(0, d2r, -1), (1, d2r, -1), (2, d2r, 2)],
         "Winch2_Get_Encoder_Estimates": [(3, 1.0, -1), (-1, 1.0, 0)]},
    )  # fmt: skip
    good = att.pack(1.25, -2.5, 179.99) + enc.pack(12.5, -0.75)
    inputs, tensions = np.zeros(4), np.zeros(3)
    assert layout.run(good, inputs, tensions)
    roll, pitch, yaw = att.unpack(good[:6])
    assert inputs.tolist() == [roll * d2r, pitch * d2r, yaw * d2r, 12.5]
    assert tensions.tolist() == [-0.75, 0.0, yaw]
    for bad in (
        bytes([0xFF, 0x7F]) + good[2:],  # roll 327.67 deg: outside +-180
        good[:6] + struct.pack("<ff", math.nan, 0.0),  # an encoder's NaN
        good[:6] + struct.pack("<ff", 0.0, math.inf),
    ):
        inputs, tensions = np.full(4, 7.0), np.full(3, 7.0)
        assert not layout.run(bad, inputs, tensions)
        assert (inputs == 7.0).all() and (tensions == 7.0).all()  # nothing written


def _spoil(runs, codec, rate):
    """The recorded runs with faults of every kind the steady run must sort out."""
    rng = random.Random(14)
    names = ("IMU_Attitude", "IMU_Rates", "LoadCell1", "LoadCell2", "GNSS_Velocity",
             "Winch2_Get_Encoder_Estimates", "Turntable_Get_Encoder_Estimates")  # fmt: skip
    ids = {name: codec.compiled[name].frame_id for name in names}
    enc = codec.compiled["Winch2_Get_Encoder_Estimates"]
    tt = codec.compiled["Turntable_Get_Encoder_Estimates"]

    def put(run, name, data):
        for j, m in enumerate(run):
            if m.arbitration_id == ids[name]:
                run[j] = Frame(m.arbitration_id, False, m.dlc, data)

    def data_of(run, name):
        return next((bytes(m.data) for m in run if m.arbitration_id == ids[name]), None)

    frozen_from, frozen_to = 150, 150 + int(1.5 * rate)  # past FS_FRZ_TMO (1 s)
    held = {}
    out = []
    for k, run in enumerate(runs):
        run = list(run)
        if k % 11 == 3 and held.get("LoadCell2") is not None:  # the last period's bytes
            put(run, "LoadCell2", held["LoadCell2"])
        if frozen_from <= k < frozen_to:  # one load cell standing still: frozen
            held.setdefault("LoadCell1", data_of(run, "LoadCell1"))
            put(run, "LoadCell1", held["LoadCell1"])
        if k % 13 == 5:
            put(run, "Winch2_Get_Encoder_Estimates", enc.pack(math.nan, 0.5))
        if k % 23 == 11:
            put(run, "Turntable_Get_Encoder_Estimates", tt.pack(0.25, math.inf))
        if k % 17 == 7:  # a roll code beyond the DBC's +-180 deg
            put(run, "IMU_Attitude", bytes([0xFF, 0x7F]) + data_of(run, "IMU_Attitude")[2:])
        if k % 29 == 13:
            put(run, "IMU_Rates", bytes(rng.getrandbits(8) for _ in range(6)))
        if k % 31 == 17:
            put(run, "GNSS_Velocity", bytes(rng.getrandbits(8) for _ in range(6)))
        if k % 37 == 19:  # a frame lost: another run of ids
            run = [m for m in run if m.arbitration_id != ids["IMU_Rates"]]
        held["LoadCell2"] = data_of(run, "LoadCell2")
        if k % 41 == 21:  # the sync in a run of its own: the state between is compared
            out += [run[:-1], run[-1:]]
        else:
            out.append(run)
    return out


def _state(fc):
    est, fs = fc.est, fc.fs
    return {
        "inputs": _bits(est._inputs), "filtered": _bits(est._filtered), "x": _bits(est.x),
        "last": dict(est.last), "alt": (est.alt_meas, est.alt_vz), "rejected": est.rejected,
        "rate_frames": est._rate_frames, "tension_t": list(est.tension_t_us),
        "turn": (est.base_turn, est.last_turntable_us), "tensions": _bits(fc.tensions),
        "last_bytes": list(fc._last_bytes.items()), "why": list(fc.sensor_why.items()),
        "window": list(fs.window_ids.items()), "vehicle_us": fs.last_vehicle_us,
        "lc": list(fs.lc_last_us), "wind": (fs.wind_last_us, fc.wind_raw if hasattr(
            fc, "wind_raw") else None, fc.wind_dir_raw),  # fmt: skip
        "drives": [(d.state, d.error, d.last_heartbeat_us) for d in (*fc.drives, fc.turntable)],
        "commands": _bits(fc.commands), "now": fc.now_us,
        "counters": (fc.counters.frames, fc.counters.out_of_range, fc.counters.frozen_frames,
                     fc.counters.bad_frames, fc.counters.unknown_frames, fc.counters.events),
        "fs_events": fs.status(),
    }  # fmt: skip


def test_steady_run_leaves_the_firmware_as_the_python_path(short_values, tmp_path, monkeypatch):
    sc = load_scenario(SHORT)
    codec = CanCodec(frame_type=Frame)
    runs = _spoil(record_frame_runs(short_values, 6.0), codec, sc.control_rate)
    calls = {True: 0, False: 0}

    def counted(*args):
        steady = kernel(*args)
        calls[steady] += 1
        return steady

    kernel = flight_controller.steady_run
    monkeypatch.setattr(flight_controller, "steady_run", counted)
    fast, ref = twin_controllers(short_values, sc, codec, f"steady-run-{id(tmp_path)}")
    ref.steady_runs = False
    for k, run in enumerate(runs):
        fast.on_frames(run)
        ref.on_frames(run)
        a, b = _state(fast), _state(ref)
        assert a == b, (k, [key for key in a if a[key] != b[key]])
    # most runs compiled and steady; the spoilt ones refused by the kernel, or before it
    assert calls[True] > 0.6 * len(runs) and calls[False] > 0.05 * len(runs)
    assert calls[True] + calls[False] < len(runs)  # the frozen stretch: refused before it
    # the flight's calls have the types of the call that loaded the kernel at the start
    assert len(kernel.signatures) == 1
    assert fast.counters.frozen_frames > 0 and fast.counters.out_of_range > 0
    assert fast.est.rejected > 0 and fast.armed
    for fc in (fast, ref):
        fc.bus.shutdown()
