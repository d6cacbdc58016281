"""The control task's steady period compiled (``firmware/control_period.py``, through
``FlightController._steady_control``) leaves the firmware exactly as the control task in
Python does (``compiled_control`` False): the estimate, the set-point ramp and its rates,
the altitude leash and its notice, the pitch ceiling's notices, the law's integral and
commands, the drive tracking, bit for bit.

Two controllers take the same recorded runs of a flight (``tests/data/short.toml``: a
+5 m, +2 deg step at 2 s), one with the compiled steady period and one without, with a
short altitude leash (it holds and lets go in the climb) and a pitch ceiling under the
step's pitch; the flight leaves the steady period and comes back: the attitude frames
lost for a while (a stale input, then the failsafe), the altitude acceleration limit set
and cleared in flight, the wind-scheduled speed limit and the stall guard likewise.
After every run the two are the same, and most periods did take the compiled call.
"""

import struct

import numpy as np
from rig_files import DATA, record_frame_runs, twin_controllers

from firmware import flight_controller
from firmware.can.database import CanCodec
from plant_sim.scenario import load_scenario
from tools.rig.inproc_bus import Frame

SHORT = DATA / "short.toml"


def _bits(values):
    return [struct.pack("<d", float(v)) for v in np.ravel(values)]


def _state(fc):
    c, est, fs = fc.ctl, fc.est, fc.fs
    return {
        "x_est": _bits(fc.x_est), "x": _bits(est.x), "filtered": _bits(est._filtered),
        "refs": (est.att_reference.innov, est.alt_reference.value, est.alt_reference.innov,
                 est.alt_filter.value, est._burst, est._rate_frames, est.filtered_once),
        "att_ref": _bits(est.att_reference.value), "pos_f": _bits(est.pos_filter.value),
        "setpoint": _bits(fc.setpoint or ()), "rates": _bits(fc.setpoint_rate),
        "target": fc.target, "alt_speed": fc._alt_speed, "leash": fc.alt_leash_held,
        "pitch_limited": fc.pitch_limited, "commands": _bits(fc.commands),
        "law": (_bits(c.integral), _bits(c.u_prev), _bits(c.error), _bits(c.unconstrained),
                c.limited.tolist(), c.integrating),
        "track": (list(fs.track), list(fs.v_model)), "events": list(fc.counters.events),
        "mode": (fc.mode, fc.armed), "failsafes": fs.status(),
    }  # fmt: skip


def test_steady_control_is_the_control_task(short_values, tmp_path, monkeypatch):
    sc = load_scenario(SHORT)
    # a leash short enough to hold in the climb, a pitch ceiling (8 m/s) under the step's
    flown = {**short_values, "CTL_ALT_LEASH": 0.4, "ENV_PITCH_HW": 2.0, "ENV_HW_FULL": 8.5}
    runs = record_frame_runs(flown, 6.0)  # the frames of the flight the twins fly
    codec = CanCodec(frame_type=Frame)
    att = codec.compiled["IMU_Attitude"].frame_id
    calls = [0]

    def counted(*args):
        calls[0] += 1
        return kernel(*args)

    kernel = flight_controller.control_period
    monkeypatch.setattr(flight_controller, "control_period", counted)
    fast, ref = twin_controllers(flown, sc, codec, f"steady-control-{id(tmp_path)}")
    ref.compiled_control = False
    for k, run in enumerate(runs):
        if 420 <= k < 470:  # the AHRS silent for half a second
            run = [m for m in run if m.arbitration_id != att]
        for fc in (fast, ref):
            if k == 300:
                fc.p.set("CTL_ALT_ACC", 0.05)
            if k == 340:
                fc.p.set("CTL_ALT_ACC", 0.0)
            if k == 360:
                fc.p.set("WNCH_SPD_LW", 0.5)
            if k == 380:
                fc.p.set("WNCH_SPD_LW", -1.0)
            if k == 390:  # the stall guard on, under the pitch flown: it acts
                fc.p.set("SG_PITCH", 2.0)
            if k == 410:
                fc.p.set("SG_PITCH", -1.0)
            fc.on_frames(run)
        a, b = _state(fast), _state(ref)
        assert a == b, (k, [key for key in a if a[key] != b[key]])
    texts = [text for _, _, text in fast.counters.events]
    assert any(t.startswith("altitude ramp waits") for t in texts)
    assert any(t.startswith("pitch limited") for t in texts)
    assert fast.armed and 0.5 * len(runs) < calls[0] < len(runs) - 80
    # the flight's calls have the types of the call that loaded the kernel at the start
    assert len(kernel.signatures) == 1
    for fc in (fast, ref):
        fc.bus.shutdown()
