"""The estimator's compiled steady period (``steady_period``) against its Python update
(``Estimator.update_python``, the independent calculation), bit for bit: two estimators fed
the same random frames, one with the compiled path off, over periods that go in and out of
the steady case (stale inputs, gyro bursts, a fallback, a turned base, slack and silent
load cells, yaw differences across +-pi); and ``_remainder`` against ``math.remainder``,
the half-way cases included."""

from __future__ import annotations

import math

import numpy as np

from firmware.estimator import Estimator, _remainder
from firmware.parameters import ParamStore

DT_US = 10_000


def test_remainder_is_math_remainder():
    rng = np.random.default_rng(51)
    two_pi = 2.0 * math.pi
    xs = list(rng.normal(0.0, 10.0, 20000)) + list(rng.uniform(-30.0, 30.0, 20000))
    xs += [k * 0.5 * two_pi for k in range(-9, 10)]  # exact multiples and half-way points
    xs += [0.0, -0.0, 1e-300, -1e-300, math.pi, -math.pi, 3.0 * math.pi, 1e6, -1e6]
    xs += [math.nextafter(math.pi, 0.0), math.nextafter(math.pi, 4.0)]
    for x in xs:
        for y in (two_pi, 1.0, 0.75, -two_pi):
            got, want = _remainder(float(x), y), math.remainder(float(x), y)
            assert np.float64(got).tobytes() == np.float64(want).tobytes(), (x, y, got, want)
    for x in (3.0, 5.0, -3.0, -5.0, 1.0, 7.0):  # half-way by 2: the even multiple
        assert _remainder(x, 2.0) == math.remainder(x, 2.0)


def _params() -> ParamStore:
    p = ParamStore()
    p.update({"TETH_EA": 1.0e6, "WNCH_LEN0_1": 100.0, "WNCH_LEN0_2": 95.0, "WNCH_LEN0_3": 95.0,
              "EST_LEN_DB": 0.05, "TETH_ATT1_X": 4.0, "WNCH_POS2_N": -30.0,
              "WNCH_POS2_E": 40.0, "WNCH_POS3_N": -30.0, "WNCH_POS3_E": -40.0})  # fmt: skip
    return p


def _state(est: Estimator) -> bytes:
    parts = [est.x, est.att, est.v_body_f, est.rate_f, est.len_correction,
             est.len_correction_ref, est.att_reference.value, est.pos_filter.value]  # fmt: skip
    scalars = [est.alt_filter.value, est.alt_reference.value, est.att_innov, est.alt_innov]
    return (
        b"".join(np.asarray(a, float).tobytes() for a in parts)
        + np.array([np.nan if v is None else v for v in scalars], float).tobytes()
        + bytes([est._burst, est.att_reference.lost, est.alt_reference.lost])
    )


def test_steady_period_is_the_python_update_bit_for_bit():
    rng = np.random.default_rng(52)
    fast, slow = Estimator(_params()), Estimator(_params())
    slow.compiled = False
    steady = 0
    for k in range(6000):
        t = k * DT_US
        phase = (k // 500) % 6  # 0: all fresh; 1: yaw near +-pi; 2: drop-outs and bursts;
        yaw = rng.normal(0.0, 0.3) + (math.pi if phase == 1 else 0.0)  # 3: turned base
        yaw = math.remainder(yaw, 2.0 * math.pi)  # 4: a fallback; 5: slack, silent cells
        frames = [
            ("on_attitude", (t, rng.normal(0.0, 0.05), rng.normal(0.1, 0.05), yaw)),
            ("on_rates", (t, *rng.normal(0.0, 0.05, 3))),
            ("on_altitude", (t, 150.0 + rng.normal(0.0, 0.5), rng.normal(0.0, 0.1))),
            ("on_gnss_position", (t, *rng.normal(0.0, 2.0, 2))),
            ("on_gnss_velocity", (t, *rng.normal(0.0, 0.3, 3))),
        ]
        for i in range(3):
            frames.append(("on_encoder", (t, i, rng.normal(1.0, 0.01), rng.normal(0.0, 0.1))))
            if not (phase == 5 and i == 1 and k % 7 < 5):
                tension = rng.uniform(0.0, 40.0) if phase == 5 and i == 2 else 900.0
                frames.append(("on_tension", (t, i, tension + rng.normal(0.0, 20.0))))
        if phase == 3:
            frames.append(("on_turntable", (t, 0.3 + 0.001 * (k % 500), 0.0)))
        if phase == 2:
            if k % 40 < 6:  # the AHRS and the altimeter late for a while
                frames = [f for f in frames if f[0] not in ("on_attitude", "on_altitude")]
            if k % 50 < 5:  # a burst: two gyro frames a period
                frames.append(("on_rates", (t, *rng.normal(0.0, 0.05, 3))))
        for est in (fast, slow):
            for name, args in frames:
                getattr(est, name)(*args)
            fb = phase == 4 and k % 500 > 100
            est.att_fallback = fb and k % 3 == 0
            est.alt_fallback = fb and k % 3 == 1
            est.gnss_fallback = fb and k % 3 == 2
        steady += fast.compiled and fast._steady()
        x_fast, x_slow = fast.update(t, 0.01), slow.update(t, 0.01)
        assert x_fast.tobytes() == x_slow.tobytes(), k
        assert _state(fast) == _state(slow), k
    assert 2000 < steady < 5900  # both paths were taken, and often
