"""``lta campaign-compare``: paired counts, McNemar's exact test by hand, and campaigns of
different draws refused."""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import pytest

from tools.experiments.campaign_compare import CompareError, compare, mcnemar_exact

COLUMNS = ["index", "seed", "wind_mps", "turbulence_scale", "vehicle.tethers.damping_ratio",
           "status", "reason", "altitude_excursion_m", "wall_seconds"]  # fmt: skip


def _table(path, rows):
    path.mkdir(parents=True, exist_ok=True)
    with (path / "runs.csv").open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow(r)


def _runs(statuses, winds, zetas):
    return [
        [
            i,
            100 + i,
            w,
            0.5,
            z,
            s,
            "" if s == "ok" else "slack tether (min tension 0 N)",
            1.0 if s == "ok" else 12.0 * i,
            1.0,
        ]
        for i, (s, w, z) in enumerate(zip(statuses, winds, zetas, strict=True))
    ]


def test_mcnemar_exact_by_hand():
    # b = 0, c = 5: all five disagreements one way, p = 2 (1/2)^5
    assert mcnemar_exact(0, 5) == pytest.approx(2 / 32)
    # b = 1, c = 9: 2 (C(10,0) + C(10,1)) / 2^10
    assert mcnemar_exact(1, 9) == pytest.approx(2 * 11 / 1024)
    assert mcnemar_exact(3, 3) == 1.0  # symmetric: no evidence either way
    assert mcnemar_exact(0, 0) == 1.0


def test_paired_counts_bands_and_halves(tmp_path):
    winds = [5.0, 6.0, 9.0, 10.0, 13.0, 21.0]
    zetas = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    a = ["ok", "ok", "ok", "failed", "failed", "failed"]
    b = ["ok", "failed", "ok", "ok", "ok", "failed"]
    _table(tmp_path / "a", _runs(a, winds, zetas))
    _table(tmp_path / "b", _runs(b, winds, zetas))
    s = compare({"A": tmp_path / "a", "B": tmp_path / "b"})
    assert s["runs"] == 6
    assert s["success"]["A"]["ok"] == 3 and s["success"]["B"]["ok"] == 4
    (p,) = s["pairs"]
    assert (p["both_ok"], p["only_a_ok"], p["only_b_ok"], p["both_failed"]) == (2, 1, 2, 1)
    assert p["mcnemar_p"] == pytest.approx(mcnemar_exact(1, 2))
    band = {(x["wind_from"], x["wind_to"]): x for x in s["wind_bands"]}
    assert band[(4.0, 8.0)]["A"]["ok"] == 2 and band[(4.0, 8.0)]["B"]["ok"] == 1
    assert band[(20.0, 25.0)]["runs"] == 1 and band[(16.0, 20.0)]["runs"] == 0
    assert math.isnan(band[(16.0, 20.0)]["A"]["rate"])
    assert s["failure_reasons"]["A"]["slack tether"] == 3
    # lost: excursion over 50 m; the failed runs fly 12 m x their index, so of A (3, 4, 5)
    # run 5 only (60 m), of B (1, 5) run 5 only
    assert s["lost"]["A"]["ok"] == 1 and s["lost"]["B"]["ok"] == 1
    assert band[(20.0, 25.0)]["lost"] == {"A": 1, "B": 1}
    (zeta,) = [h for h in s["input_halves"] if h["input"] == "vehicle.tethers.damping_ratio"]
    # median 0.25: the lower half (0, 0.1, 0.2) A passes all, the upper (0.3-0.5) none
    assert zeta["A"]["low"]["ok"] == 3 and zeta["A"]["high"]["ok"] == 0
    assert zeta["B"]["low"]["ok"] == 2 and zeta["B"]["high"]["ok"] == 2
    # the constant input (turbulence 0.5 in every run) has no halves
    assert all(h["input"] != "turbulence_scale" for h in s["input_halves"])


def test_different_draws_refused(tmp_path):
    winds = [5.0, 6.0]
    _table(tmp_path / "a", _runs(["ok", "ok"], winds, [0.1, 0.2]))
    _table(tmp_path / "b", _runs(["ok", "ok"], winds, [0.1, 0.25]))
    with pytest.raises(CompareError, match="run 1 drew vehicle.tethers.damping_ratio"):
        compare({"A": tmp_path / "a", "B": tmp_path / "b"})


def test_cli_bad_input_one_line_exit_2(tmp_path):
    _table(tmp_path / "a", _runs(["ok"], [5.0], [0.1]))
    for argv, needle in (
        (["A=" + str(tmp_path / "a"), "B=" + str(tmp_path / "none")], "runs.csv not found"),
        (["A=" + str(tmp_path / "a")], "at least two campaigns"),
        (["nodir"], "expected NAME=DIR"),
    ):
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "tools.cli",
                "campaign-compare",
                *argv,
                "--out",
                str(tmp_path / "out"),
            ],
            capture_output=True,
            text=True,
        )
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2, r.stderr
        assert len(lines) == 1 and needle in lines[0], r.stderr
    assert not (tmp_path / "out" / "compare.md").exists()


def test_lines_held_growth_of_the_nominal_and_a_forward_centre_of_pressure():
    """The nominal bat35 at 12.5 m/s, 10 deg, diverges with the lines held no faster than
    the class bound 0.05 /s; its aerodynamic reference point 1.3 m forward (the
    sensitivity study's +cp_dx, a destabilising moment arm for the lift) diverges faster
    (the sensitivity table: unstable at every wind with the nominal gains)."""
    from plant_sim.vehicle import load_vehicle
    from tools.design.sensitivity import perturbed
    from tools.experiments.campaign_compare import GROWTH_CLASSES, lines_held_growth

    v = load_vehicle()
    g0 = lines_held_growth(v, 12.5)
    g1 = lines_held_growth(perturbed(v, "cp_dx", 1.337), 12.5)
    assert g0 is not None and g0 <= GROWTH_CLASSES[0]
    assert g1 > GROWTH_CLASSES[1]


def test_wind_band_edges():
    """Bands [a, b), the last closed: 8 m/s is the second band, 25 the last, 3.9 none."""
    from tools.experiments.campaign_report import WIND_BANDS, wind_band

    assert wind_band(4.0) == 0 and wind_band(7.999) == 0 and wind_band(8.0) == 1
    assert wind_band(25.0) == len(WIND_BANDS) - 2
    assert wind_band(3.9) is None and wind_band(25.1) is None
