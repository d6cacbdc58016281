"""Every point of the whole-envelope schedules (``--design lqi`` and ``lqi-tension``)
decays at >= 0.02 /s with roll controlled at every point, in the continuous loop and in the
firmware's discrete loop, assembled here from the gains the firmware is given (its
``SCH<p>_*`` parameters through firmware.gain_schedule.GainSchedule); midway between points
the firmware's interpolated gains, on the plant linearised there, decay at >= 0.02 /s too.
Bad input to ``lta compare-designs`` (a wind outside 4-25 m/s, an unknown design) is one
line on stderr and exit status 2."""

import math

import numpy as np
import pytest

from firmware.gain_schedule import GainSchedule
from plant_sim.trim import trim
from plant_sim.vehicle import load_vehicle
from tools import cli
from tools.design.control_design import augmented_continuous, augmented_discrete, discretise
from tools.design.envelope_design import build_envelope_schedule
from tools.design.linearise import linearise
from tools.design.schedule_builder import DEFAULT_WINDS, OUTPUT_INDEX, schedule_params

MIN_DECAY = 0.02


@pytest.fixture(scope="module", params=["lqi", "lqi-tension"])
def schedule(request):
    veh = load_vehicle()
    return veh, build_envelope_schedule(veh, DEFAULT_WINDS, request.param)


def _decays(a, b, c, ad, bd, kd, kp, ki, dt):
    a_aug, _ = augmented_continuous(a, b, c, kd, kp, ki)
    phi, _ = augmented_discrete(ad, bd, c, kd, kp, ki, dt)
    cont = -np.max(np.linalg.eigvals(a_aug).real)
    disc = -math.log(np.max(np.abs(np.linalg.eigvals(phi)))) / dt
    return cont, disc


def test_every_point_decays_with_roll(schedule):
    _, designs = schedule
    sched = GainSchedule(schedule_params(designs))
    for d in designs:
        assert d.output_names == ("altitude", "pitch", "roll")
        k, kp, ki, x0 = sched.at(d.wind_speed)  # what the firmware holds for this point
        cols = [OUTPUT_INDEX[o] for o in d.output_names]
        cont, disc = _decays(d.A, d.B, d.C, d.Ad, d.Bd, k, kp[:, cols], ki[:, cols], d.dt)
        assert cont >= MIN_DECAY, (d.wind_speed, cont)
        assert disc >= MIN_DECAY, (d.wind_speed, disc)
        assert np.all(np.abs(ki[:, OUTPUT_INDEX["roll"]]) > 0)


def test_interpolated_gains_midway_decay(schedule):
    veh, designs = schedule
    sched = GainSchedule(schedule_params(designs))
    for d0, d1 in zip(designs[:-1], designs[1:], strict=True):
        w = 0.5 * (d0.wind_speed + d1.wind_speed)
        lin = linearise(trim(veh, w, d0.altitude, d0.pitch))
        k, kp, ki, _ = sched.at(w)
        ad, bd = discretise(lin, d0.dt)
        cont, disc = _decays(lin.A, lin.B, lin.C, ad, bd, k, kp, ki, d0.dt)
        assert min(cont, disc) >= MIN_DECAY, (w, cont, disc)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--winds", "3"], "outside the envelope"),
        (["--winds", "8", "26"], "outside the envelope"),
        (["--designs", "mpc"], "unknown design"),
        (["--winds", "8", "--turb-winds", "10"], "not among --winds"),
    ],
)
def test_compare_designs_bad_input_one_line_exit_2(argv, words, tmp_path, capsys):
    rc = cli.main(["compare-designs", "--out", str(tmp_path), *argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and words in err and len(err.splitlines()) == 1


def test_split_schedule_decays_between_winds_and_pitches():
    """``lqi-split`` over the whole envelope: half-way between its winds, at its layers'
    pitches and half-way between them, the gains the firmware interpolates (from the
    ``SCH<p>_*`` parameters) decay at >= 0.02 /s on the plant linearised there; an output
    whose integral column is zero everywhere there (roll left out) is not in the loop."""
    from tools.design.envelope_design import OUTPUTS3, SPLIT_PITCHES

    veh = load_vehicle()
    designs = build_envelope_schedule(veh, DEFAULT_WINDS, "lqi-split")
    sched = GainSchedule(schedule_params(designs))
    halves = zip(SPLIT_PITCHES[:-1], SPLIT_PITCHES[1:], strict=True)
    pitches = sorted(set(SPLIT_PITCHES) | {0.5 * (a + b) for a, b in halves})
    for w0, w1 in zip(DEFAULT_WINDS[:-1], DEFAULT_WINDS[1:], strict=True):
        w = 0.5 * (w0 + w1)
        for pd in pitches:
            k, kp, ki, _ = sched.at(w, math.radians(pd))
            lin = linearise(trim(veh, w, 150.0, math.radians(pd)))
            ad, bd = discretise(lin, designs[0].dt)
            used = [j for j in range(3) if np.any(ki[:, j] != 0.0)]
            c = lin.C[lin.output_rows(tuple(OUTPUTS3[j] for j in used))]
            cont, disc = _decays(lin.A, lin.B, c, ad, bd, k, kp[:, used], ki[:, used],
                                 designs[0].dt)  # fmt: skip
            assert min(cont, disc) >= MIN_DECAY, (w, pd, cont, disc)
