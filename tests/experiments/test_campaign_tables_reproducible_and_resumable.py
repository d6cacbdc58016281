"""A campaign on a real Dask cluster (2 worker processes on 127.0.0.1, the real in-process
closed loop): the same seed gives the same table; a campaign stopped half way (and torn
mid-line) and resumed gives the same table as one that ran through; ``--only i`` re-runs
run i alone into the same row; the row's metrics agree with a calculation by hand from the
run's truth.csv."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from tools.cli import main
from tools.experiments.campaign import RUNS_CSV, WALL_COLUMN, load_campaign, run_campaign

CAMPAIGN = """
[campaign]
name = "test"
seed = {seed}
runs = 4
duration = 12.0

[vehicle.perturb]
"body.mass" = {{ dist = "normal", rel_sigma = 0.03 }}
helium_purity = {{ dist = "uniform", low = 0.95, high = 1.0 }}
"aero.CL_alpha" = {{ dist = "normal", rel_sigma = 0.1 }}
"tethers.youngs_modulus" = {{ dist = "normal", rel_sigma = 0.1 }}
"winch.time_constant" = {{ dist = "uniform", low = 0.5, high = 1.0 }}

[initial]
altitude = 150.0
pitch = 5.0

[[setpoints]]
time = 2.0
altitude = 153.0
pitch = 8.0

[wind]
mean_speed = {{ dist = "weibull", shape = 2.0, scale = 10.0, min = 6.0, max = 14.0 }}
turbulence_scale = {{ dist = "uniform", low = 0.0, high = 1.0 }}
shear_exponent = {{ dist = "uniform", low = 0.1, high = 0.2 }}

[[wind.gusts]]
probability = 0.5
start = {{ dist = "uniform", low = 4.0, high = 8.0 }}
duration = 2.0
amplitude = {{ dist = "uniform", low = 1.0, high = 3.0 }}

[success]
evaluate_after = 6.0
altitude_band = 2.0
"""


def write_campaign(path: Path, seed: int) -> Path:
    path.write_text(CAMPAIGN.format(seed=seed))
    return path


def table(out: Path) -> list[list[str]]:
    """runs.csv without the wall-time column (the one column that is not deterministic)."""
    with (out / RUNS_CSV).open(newline="") as f:
        rows = list(csv.reader(f))
    w = rows[0].index(WALL_COLUMN)
    return [r[:w] + r[w + 1 :] for r in rows]


@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import Client, LocalCluster

    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
    ) as lc, Client(lc) as client:  # fmt: skip
        yield client


@pytest.fixture(scope="module")
def baseline(tmp_path_factory, cluster):
    """The uninterrupted campaign (4 runs)."""
    base = tmp_path_factory.mktemp("campaign")
    src = write_campaign(base / "test.toml", seed=5)
    out = base / "full"
    s = run_campaign(load_campaign(src), out, client=cluster, progress=lambda *_: None)
    return src, out, s


def test_same_seed_same_table(baseline, cluster, tmp_path):
    src, out, s = baseline
    assert s["ran"] == 4 and s["workers"] == 2
    t1 = table(out)
    assert [r[0] for r in t1[1:]] == ["0", "1", "2", "3"]  # sorted by index
    head = t1[0]
    for r in t1[1:]:
        row = dict(zip(head, r, strict=True))
        assert row["status"] in ("ok", "failed"), row
        assert math.isfinite(float(row["altitude_excursion_m"]))
        assert float(row["tension_min_N"]) <= float(row["tension_max_N"])
        assert 6.0 <= float(row["wind_mps"]) <= 14.0
    assert len({r[head.index("wind_mps")] for r in t1[1:]}) == 4  # really sampled per run
    again = tmp_path / "again"
    run_campaign(load_campaign(src), again, client=cluster, progress=lambda *_: None)
    assert table(again) == t1
    # and the comparison can fail: another seed, another table
    other = tmp_path / "other"
    other_src = write_campaign(tmp_path / "other.toml", seed=6)
    run_campaign(load_campaign(other_src), other, runs=2, client=cluster, progress=lambda *_: None)
    assert table(other)[1:] != t1[1:3]


def test_resumed_campaign_equals_uninterrupted(baseline, cluster, tmp_path, capsys):
    src, full, _ = baseline
    out = tmp_path / "resumed"
    s = run_campaign(load_campaign(src), out, runs=2, client=cluster, progress=lambda *_: None)
    assert s["ran"] == 2
    first = (out / RUNS_CSV).read_text()
    # stopped while writing a row: the torn line is dropped, the run done again
    with (out / RUNS_CSV).open("a") as f:
        f.write("3,123,9.5,0.1")
    addr = cluster.scheduler_info()["address"]
    rc = main(["campaign", str(src), "--runs", "4", "--scheduler", addr, "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "resuming: 2 of 4 runs already" in text
    assert text.count("] run 0000") == 2  # only runs 2 and 3 were flown
    assert table(out) == table(full)
    # the two finished rows were kept as they were (wall time too: not re-run)
    assert (out / RUNS_CSV).read_text().startswith(first)


def test_only_rerun_with_a_relative_out_as_the_report_prints_it(baseline, capsys, monkeypatch):
    """The worst-runs table's re-run command names --out as given (often relative); the
    run's scenario then must not resolve its vehicle file against the run folder again."""
    src, out, _ = baseline
    monkeypatch.chdir(out.parent)
    rc = main(["campaign", str(src), "--only", "1", "--out", out.name])
    assert rc == 0
    text = capsys.readouterr().out
    assert "identical to the campaign's row 1" in text, text


def test_only_rerun_gives_the_campaign_row_and_metrics_by_hand(baseline, capsys):
    src, out, _ = baseline
    rc = main(["campaign", str(src), "--only", "2", "--out", str(out)])
    assert rc == 0
    assert "identical to the campaign's row 2" in capsys.readouterr().out
    run_dir = out / "run_00002"
    with (run_dir / "row.csv").open(newline="") as f:
        head, mine = list(csv.reader(f))
    w = head.index(WALL_COLUMN)
    assert mine[:w] == table(out)[3]
    row = dict(zip(head, mine, strict=True))

    # metrics by hand from truth.csv (csv + numpy, not the campaign's code)
    with (run_dir / "truth.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    cols = {n: np.array([float(r[i]) for r in rows[1:]]) for i, n in enumerate(rows[0])}
    t, alt = cols["t_s"], -cols["z"]
    target = np.where(t >= 2.0, 153.0, 150.0)
    ev = t >= 2.0 + 6.0
    tens = np.stack([cols[k] for k in cols if k.startswith("tension_")])
    cmds = np.stack([cols[k] for k in ("ucmd_fore", "ucmd_aft_stbd", "ucmd_aft_port")])
    veh = (run_dir / "vehicle.toml").read_text()
    assert f"mass = {row['vehicle.body.mass']}" in veh  # the true vehicle it flew
    assert float(row["altitude_excursion_m"]) == pytest.approx(
        np.max(np.abs(alt[ev] - target[ev])), rel=1e-12
    )
    assert float(row["tension_max_N"]) == tens.max()
    assert float(row["tension_min_N"]) == tens.min()
    assert float(row["tension_margin_N"]) == pytest.approx(15000.0 - tens.max(), rel=1e-12)
    assert float(row["winch_duty"]) == pytest.approx(np.mean(np.abs(cmds)) / 1.0, rel=1e-12)
    assert row["slack"] == ("true" if tens.min() < 1.0 else "false")
    excursion_ok = float(row["altitude_excursion_m"]) <= 2.0
    assert (row["status"] == "ok") == (excursion_ok and tens.min() >= 1.0 and tens.max() <= 15e3)
    # settling (2 %) of the altitude step 150 -> 153 m: the last time outside the band
    after = t >= 2.0
    out_band = np.abs((alt[after] - 150.0) / 3.0 - 1.0) > 0.02
    if not out_band.any():
        settle_alt = 0.0
    elif out_band[-1]:
        settle_alt = math.inf
    else:
        settle_alt = float(t[after][np.nonzero(out_band)[0][-1] + 1] - 2.0)
    assert float(row["settling_time_s"]) >= settle_alt
