"""The failsafes' quiet step (``FailsafeManager._quiet``: every rule's condition written out
as one test, taken while every rule is at rest) is the rules' loop, exactly.

First the test itself: on snapshots and manager states drawn from odd values (None, NaN,
inf, each threshold exactly, just either side of it), ``_quiet`` says True exactly when
every rule's condition returns None. Then two managers, one with ``quiet_steps`` False
(the loop always, the reference), are fed the same snapshots through a flight that leaves
rest and comes back (a slack tether relieved and cleared, a drive silent and back, the
wind beyond the envelope and down again, the GNSS lost, the bus silent): after every step
both managers, every rule's state and the actions are the same, and most steps were quiet.
"""

from __future__ import annotations

import dataclasses
import math
import random

from firmware.failsafe import FailsafeInputs, FailsafeManager
from firmware.parameters import ParamStore

PERIOD_US = 50_000  # the failsafe task's 20 Hz
SOURCES = ("imu_att", "imu_rate", "alt", "gnss_pos", "gnss_vel", "enc1", "enc2", "enc3")
NAN, INF = math.nan, math.inf


def _near(x: float) -> list[float]:
    """``x`` and its neighbours (a threshold exactly, just below and above it)."""
    return [x, math.nextafter(x, -INF), math.nextafter(x, INF)]


def _age_us(now_us: int, age_s: float) -> int:
    return now_us - round(age_s * 1e6)


def _odd_state(rng: random.Random, p: ParamStore, now_us: int) -> tuple:
    """A manager with odd state, and an odd snapshot for it at ``now_us``."""
    fs = FailsafeManager(p, rate=100.0)
    ages = [None, *(_age_us(now_us, a) for a in (0.0, 0.01, 0.3, 0.5, 3.0, 10.0))]
    fs.last_vehicle_us = rng.choice(ages)
    fs.error_since_us = [rng.choice([None, None, now_us]) for _ in range(3)]
    fs.track = [rng.choice([0.0, NAN, *_near(p["FS_DRV_TRK"]), -p["FS_DRV_TRK"]])
                for _ in range(3)]  # fmt: skip
    fs.lc_last_us = [rng.choice(ages) for _ in range(3)]
    fs.wind_last_us = rng.choice(ages)
    fs.wind_lp = rng.choice([None, 8.0, NAN, *_near(p["FS_WIND_MAX"])])
    fs.att_innov_lp = rng.choice([0.0, NAN, *_near(math.radians(p["FS_ATT_INNOV"]))])
    fs.alt_innov_lp = rng.choice([0.0, NAN, *_near(p["FS_ALT_INNOV"])])
    fs.bus_ratio = rng.choice([1.0, NAN, *_near(p["FS_BUS_MIN"])])
    fs.bus_dup = rng.choice([1.0, NAN, *_near(1.5)])
    fs.junk_rate = rng.choice([0.0, NAN, *_near(p["FS_BUS_JUNK"])])
    if rng.random() < 0.2:  # the wind rule's own hysteresis
        fs._by_name["wind beyond envelope"].active = True
    tensions = [900.0, NAN, INF, *_near(p["FS_TENS_MIN"]), *_near(p["FS_TENS_MAX"])]
    inputs = FailsafeInputs(
        now_us=now_us,
        sensor_age_s={s: rng.choice([0.01, INF, NAN, *_near(p["FS_SENS_TMO"])]) for s in SOURCES},
        sensor_why={},
        drive_heartbeat_us=tuple(rng.choice(ages) for _ in range(3)),
        drive_error_seen=(0x800, 0, 0),
        tensions=tuple(rng.choice(tensions) for _ in range(3)),
        line_slip_m=tuple(rng.choice([0.0, NAN, *_near(p["FS_SLIP_M"]), -p["FS_SLIP_M"] * 2])
                          for _ in range(3)),  # fmt: skip
        wind_raw=8.0, alt_innov=0.0, att_innov=0.0,
        gcs_lost=rng.random() < 0.05,
        setpoint=(150.0, 0.1, 0.0),
    )  # fmt: skip
    fs.inputs = inputs
    return fs, inputs


#: healthy values of the manager's state and of the snapshot, as functions of the time
HEALTHY = {
    "last_vehicle_us": lambda t: t - 10_000, "error_since_us": lambda t: [None] * 3,
    "track": lambda t: [0.0] * 3, "lc_last_us": lambda t: [t - 10_000] * 3,
    "wind_last_us": lambda t: t - 10_000, "wind_lp": lambda t: 8.0,
    "att_innov_lp": lambda t: 0.0, "alt_innov_lp": lambda t: 0.0, "bus_ratio": lambda t: 1.0,
    "bus_dup": lambda t: 1.0, "junk_rate": lambda t: 0.0,
}  # fmt: skip
STATE = sorted(HEALTHY)
HEALTHY_INPUTS = {
    "sensor_age_s": lambda t: dict.fromkeys(SOURCES, 0.01),
    "drive_heartbeat_us": lambda t: (t - 10_000,) * 3,
    "tensions": lambda t: (900.0, 700.0, 700.0), "line_slip_m": lambda t: (0.0, 0.0, 0.0),
    "gcs_lost": lambda t: False,
}  # fmt: skip


def test_the_quiet_test_is_every_condition_none():
    rng = random.Random(14)
    p = ParamStore()
    quiet = loud = 0
    for k in range(4000):
        now_us = 10_000_000 + k * PERIOD_US
        # most draws leave all but a few values healthy, so both answers come often
        fs, inputs = _odd_state(rng, p, now_us)
        if rng.random() < 0.7:
            for name in rng.sample(STATE, rng.randrange(len(STATE))):
                setattr(fs, name, HEALTHY[name](now_us))
            fs.inputs = dataclasses.replace(inputs, **{
                name: HEALTHY_INPUTS[name](now_us)
                for name in rng.sample(sorted(HEALTHY_INPUTS), rng.randrange(6))
            })  # fmt: skip
        expected = all(r.condition(now_us) is None for r in fs.rules)
        assert fs._quiet(now_us) is expected, k
        quiet += expected
        loud += not expected
    assert quiet > 100 and loud > 100


def _healthy(now_us: int, **over) -> FailsafeInputs:
    base = FailsafeInputs(
        now_us=now_us, sensor_age_s=dict.fromkeys(SOURCES, 0.01), sensor_why={},
        drive_heartbeat_us=(now_us - 10_000,) * 3, drive_error_seen=(0, 0, 0),
        tensions=(900.0, 700.0, 700.0), line_slip_m=(0.0, 0.0, 0.0), wind_raw=8.0,
        alt_innov=0.0, att_innov=0.0, gcs_lost=False, setpoint=(150.0, 0.1, 0.0),
    )  # fmt: skip
    return dataclasses.replace(base, **over)


def _state(fs: FailsafeManager, actions) -> dict:
    rules = [{k: v for k, v in vars(r).items() if k != "condition"} for r in fs.rules]
    own = {k: v for k, v in vars(fs).items()
           if k not in ("p", "rules", "_by_name", "_relieve_rules", "inputs", "_actions",
                        "quiet_steps", "_quiet", "_at_rest")}  # fmt: skip
    return {"rules": rules, "manager": own, "actions": dataclasses.asdict(actions),
            "status": fs.status()}  # fmt: skip


def test_quiet_steps_leave_the_manager_as_the_rules_loop():
    p = ParamStore()
    fast, ref = FailsafeManager(p, rate=100.0), FailsafeManager(p, rate=100.0)
    ref.quiet_steps = False
    quiet = [0]
    kernel = fast._quiet

    def counted(now_us):
        answer = kernel(now_us)
        quiet[0] += answer
        return answer

    fast._quiet = counted
    now_us, heard = 0, 0
    for k in range(1200):  # 60 s
        now_us += PERIOD_US
        over = {}
        if 100 <= k < 140:
            over["tensions"] = (900.0, 30.0, 700.0)  # tether 2 slack
        if 160 <= k < 170:
            over["tensions"] = (900.0, NAN, 700.0)  # a NaN tension: no rule
        if 200 <= k < 260:
            over["drive_heartbeat_us"] = (now_us - 10_000, now_us - 10_000, heard)
        else:
            heard = now_us - 10_000
        if 300 <= k < 500:
            over["wind_raw"] = 40.0  # beyond FS_WIND_MAX once low-passed
        if 600 <= k < 640:
            over["sensor_age_s"] = {**dict.fromkeys(SOURCES, 0.01), "gnss_pos": 2.0}
        if 700 <= k < 720:
            over["line_slip_m"] = (0.0, 0.0, 0.9)  # a warning
        if 800 <= k < 810:
            over["gcs_lost"] = True
        silent = 900 <= k < 920  # no vehicle frame: the bus silent
        for fs in (fast, ref):
            if not silent:
                for name in ("IMU_Attitude", "LoadCell1", "LoadCell2", "LoadCell3"):
                    for j in range(5):
                        fs.on_vehicle_frame(name, now_us - 40_000 + 10_000 * j)
                fs.on_vehicle_frame("Anemometer", now_us - 10_000)
        if k == 1000:  # a parameter changed in flight: a rule trips on it, then not
            p.set("FS_TENS_MAX", 800.0)
        if k == 1010:
            p.set("FS_TENS_MAX", 12000.0)
        a = fast.step(_healthy(now_us, **over))
        b = ref.step(_healthy(now_us, **over))
        sa, sb = _state(fast, a), _state(ref, b)
        assert sa == sb, (k, [key for key in sa if sa[key] != sb[key]])
    seen = {name for name, _ in fast.status()["history"].items()}
    assert {"tether 2 slack", "winch 3 silent", "wind beyond envelope", "GNSS lost",
            "tether 3 slip", "ground link lost", "CAN bus silent",
            "tether 1 overload"} <= seen  # fmt: skip
    assert fast.status()["active"] == [] and 300 < quiet[0] < 1200
