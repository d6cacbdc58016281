"""The per-period snapshot made without the frozen dataclass's checks
(``FailsafeInputs.of``) is the constructor's object: equal,
field for field, frozen all the same, and a missing or unknown field is the constructor's
error. The estimator's ages written out (``health``, ``encoder_ages``) are ``age_s`` of
each input, never heard included."""

from __future__ import annotations

import dataclasses
import math

import pytest

from firmware.estimator import SOURCES, Estimator
from firmware.failsafe import FailsafeInputs
from firmware.parameters import ParamStore

FIELDS = dict(
    now_us=1_250_000, sensor_age_s={"alt": 0.01, "enc1": math.inf}, sensor_why={"alt": "silent"},
    drive_heartbeat_us=(1, None, 3), drive_error_seen=(0, 0x800, 0), tensions=(900.0, 1.5, 2.0),
    line_slip_m=(0.0, -0.25, 0.5), wind_raw=None, alt_innov=0.1, att_innov=-0.2,
    gcs_lost=False, setpoint=(150.0, 0.1, 0.0),
)  # fmt: skip


def test_failsafe_inputs_of_is_the_constructors():
    fast, made = FailsafeInputs.of(**FIELDS), FailsafeInputs(**FIELDS)
    assert type(fast) is FailsafeInputs and fast == made
    assert dataclasses.asdict(fast) == dataclasses.asdict(made)
    assert dataclasses.replace(fast, wind_raw=8.0) == dataclasses.replace(made, wind_raw=8.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.now_us = 0
    with pytest.raises(TypeError):
        FailsafeInputs.of(**{k: v for k, v in FIELDS.items() if k != "gcs_lost"})
    with pytest.raises(TypeError):
        FailsafeInputs.of(**FIELDS, extra=1)


def test_health_and_encoder_ages_are_age_s_of_each():
    est = Estimator(ParamStore())
    est.last.update(imu_att=1_000_000, enc1=900_000, enc3=999_999)  # the rest never heard
    t = 1_020_000
    assert est.health(t) == {s: est.age_s(s, t) for s in SOURCES}
    assert est.health(t)["alt"] == math.inf and est.health(t)["imu_att"] == 0.02
    assert est.encoder_ages(t) == tuple(est.age_s(s, t) for s in ("enc1", "enc2", "enc3"))
    assert est.encoder_ages(t)[1] == math.inf
