"""The multi-model gain search (tools/design/multi_model.py) against hand answers, and the
sampled vehicles against their declared ranges."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant_sim.trim import trim
from plant_sim.vehicle import load_vehicle
from tools.design import envelope_design as ed
from tools.design import multi_model as mm
from tools.design.sensitivity import derived_ranges, loop_decay


def _scalar_models(a):
    """Models x' = a_m x + u closed by u = -theta x: decay theta - a_m (a hand result)."""
    a = np.asarray(a, float)
    return lambda theta: float(theta[0]) - a


def test_noise_ceiling_binds_the_answer_is_the_ceiling():
    # a = 0 (nominal), 0.3, 0.6: every model would decay at the 0.05 cap from theta 0.65,
    # the noise 0.01 |theta| allows at most 0.5, and the cost falls all the way to it
    decays = _scalar_models([0.0, 0.3, 0.6])
    theta, info = mm.robust_row([0.1], decays, lambda th: 0.01 * abs(float(th[0])), 0.005,
                                mm.model_weights(3))  # fmt: skip
    assert theta[0] == pytest.approx(0.5, abs=2e-3)
    assert info["noise"] <= 0.005 * (1 + 1e-9)
    assert info["stable0"] == 1 and info["stable"] == 2
    assert info["cost"] < info["cost0"]


def test_room_enough_every_model_reaches_the_cap():
    decays = _scalar_models([0.0, 0.3, 0.6])
    theta, info = mm.robust_row([0.1], decays, lambda th: 0.01 * abs(float(th[0])), 0.01,
                                mm.model_weights(3))  # fmt: skip
    assert np.all(decays(theta) >= mm.MM_CAP - 1e-3)
    assert abs(theta[0]) <= 1.0 + 1e-9
    assert info["stable"] == 3


def test_nominal_floor_is_never_given_up():
    # the nominal decays as 0.1 - theta, the other as theta - 0.3: the other cannot be
    # stabilised without the nominal falling under its 0.025 floor (theta <= 0.075)
    def decays(th):
        return np.array([0.1 - th[0], th[0] - 0.3])

    theta, info = mm.robust_row([0.0], decays, lambda th: 0.0 * th[0] + 1e-3, 1.0,
                                mm.model_weights(2))  # fmt: skip
    assert decays(theta)[0] >= mm.MM_NOMINAL_MIN_DECAY - 1e-6
    assert theta[0] == pytest.approx(0.075, abs=2e-3)


def test_a_further_ceiling_binds_as_the_noise_does():
    # as the noise case with the noise loose: a gust ceiling 0.4 on |theta| binds instead
    decays = _scalar_models([0.0, 0.3, 0.6])
    theta, info = mm.robust_row([0.1], decays, lambda th: 0.0 * th[0] + 1e-3, 1.0,
                                mm.model_weights(3),
                                ceilings=[("gust", lambda th: abs(float(th[0])), 0.4)])  # fmt: skip
    assert theta[0] == pytest.approx(0.4, abs=2e-3)
    assert info["gust0"] == pytest.approx(0.1) and info["gust"] <= 0.4 * (1 + 1e-9)
    with pytest.raises(ValueError, match=r"ceilings\['gust'\]: expected a limit > 0"):
        mm.robust_row([0.1], decays, lambda th: 1e-3, 1.0, mm.model_weights(3),
                      ceilings=[("gust", lambda th: 0.0, 0.0)])  # fmt: skip


def test_a_floor_binds_from_below():
    # the noise loose, the models would reach the cap at theta 0.65; a floor f = 0.5 - theta
    # >= 0.1 (the undamped tether's decay, in the design) stops theta at 0.4
    decays = _scalar_models([0.0, 0.3, 0.6])
    floor = ("undamped", lambda th: 0.5 - float(th[0]), 0.1)
    theta, info = mm.robust_row([0.1], decays, lambda th: 0.0 * th[0] + 1e-3, 1.0,
                                mm.model_weights(3), floors=[floor])  # fmt: skip
    assert theta[0] == pytest.approx(0.4, abs=2e-3)
    assert info["undamped0"] == pytest.approx(0.4) and info["undamped"] >= 0.1 * (1 - 1e-9)
    with pytest.raises(ValueError, match=r"floors\['undamped'\]: expected a limit > 0"):
        mm.robust_row([0.1], decays, lambda th: 1e-3, 1.0, mm.model_weights(3),
                      floors=[("undamped", lambda th: 1.0, -0.1)])  # fmt: skip


def test_tether_damping_variant_moves_the_damping_alone():
    v = load_vehicle()
    u = mm.tether_damping_variant(v, 0.0)
    assert u.data["tethers"]["damping_ratio"] == 0.0 != v.data["tethers"]["damping_ratio"]
    # nothing else of the vehicle moves, and the vehicle given is not touched
    rest = {k: x for k, x in u.data["tethers"].items() if k != "damping_ratio"}
    assert rest == {k: x for k, x in v.data["tethers"].items() if k != "damping_ratio"}
    assert all(u.data[k] == v.data[k] for k in v.data if k != "tethers")
    assert load_vehicle().data["tethers"] == v.data["tethers"]


def test_soft_min_cost_by_hand():
    # decays 0.1 (capped to 0.05), 0.02, -0.01 (x10: -0.1); weights 3, 1, 1
    c = mm.soft_min_cost(np.array([0.1, 0.02, -0.01]), np.array([3.0, 1.0, 1.0]))
    assert c == pytest.approx(-(3 * 0.05 + 0.02 - 0.1) / 5)


def test_bad_noise_limit_refused():
    with pytest.raises(ValueError, match="noise_limit"):
        mm.robust_row([0.1], _scalar_models([0.0]), lambda th: 0.0, 0.0, mm.model_weights(1))


def test_sampled_vehicles_inside_their_ranges_and_reproducible():
    v = load_vehicle()
    ranges = derived_ranges(v)
    a = mm.sample_vehicles(v, 12, seed=5)
    b = mm.sample_vehicles(v, 12, seed=5)
    c = mm.sample_vehicles(v, 12, seed=6)
    for key in mm.MM_PARAMS:
        xs = [s.data["aero"][key] for s in a]
        assert all(ranges[key].low <= x <= ranges[key].high for x in xs)
        assert len(set(xs)) == 12  # drawn, not the nominal repeated
        assert xs == [s.data["aero"][key] for s in b]
        assert xs != [s.data["aero"][key] for s in c]
    # nothing else of the vehicle moves
    assert all(s.data["body"] == v.data["body"] and s.data["tethers"] == v.data["tethers"]
               for s in a)  # fmt: skip


def test_split_design_robust_over_its_samples_at_one_point():
    """At 12.5 m/s, 10 deg: the multi-model lateral row stabilises more of eight fresh
    vehicles (another seed) than the nominal row, the nominal loop decaying at >= 0.025 /s
    on both the continuous and the discrete loop, no noisier on the winches."""
    v = load_vehicle()
    w = 12.5
    args = dict(ed.point_tuning(w))
    args.update(ed.split_tuning(w))
    args["roll_integral"] = False
    tr = trim(v, w, 150.0, math.radians(10.0))
    d0 = ed.split_lqi_design(tr, **args)
    d1 = ed.split_lqi_design(tr, lateral_vehicles=mm.sample_vehicles(v, 16, seed=11), **args)
    assert d1.extra["design"] == "lqi-split-mm" and d0.extra["design"] == "lqi-split"
    info = d1.extra["loops"]["anti"]["multi_model"]
    assert info["noise"] <= info["noise0"] * (1 + 1e-9)
    lin = mm.lateral_models([v], w, 150.0, tr.pitch)[0]
    assert min(loop_decay(lin, d1)) >= mm.MM_NOMINAL_MIN_DECAY
    fresh = mm.lateral_models(mm.sample_vehicles(v, 40, seed=99), w, 150.0, tr.pitch)
    s0 = sum(min(loop_decay(m, d0)) > 0 for m in fresh)
    s1 = sum(min(loop_decay(m, d1)) > 0 for m in fresh)
    assert s1 > s0, (s0, s1)
    # the longitudinal loop is the nominal design's: its gains on the symmetric inputs
    t, tu, sym, anti = ed.mode_transform(d0.state_names)
    k0, k1 = tu @ d0.extra["Kx"] @ t.T, tu @ d1.extra["Kx"] @ t.T
    np.testing.assert_allclose(k1[:2], k0[:2], rtol=0, atol=1e-12)


def test_warm_start_is_searched_and_kept_when_best():
    """Two optima: a model set whose cost is lowest at theta = +-1 (|theta| capped there by
    the noise): started from the nominal row +0.1 the search finds +1; warm-started at -1
    (the neighbouring point's answer) it keeps -1, the optimum nearer that point's."""
    a = np.array([0.0, 0.6])

    def decays(th):
        return abs(float(th[0])) - a  # symmetric in theta: both signs stabilise alike

    def noise(th):
        return abs(float(th[0]))

    cold, _ = mm.robust_row([0.1], decays, noise, 1.0, mm.model_weights(2), starts=(1.0,))
    warm, info = mm.robust_row([0.1], decays, noise, 1.0, mm.model_weights(2), starts=(1.0,),
                               warm=[-0.9])  # fmt: skip
    assert cold[0] > 0.6 and warm[0] < -0.6
    assert info["stable"] == 2
