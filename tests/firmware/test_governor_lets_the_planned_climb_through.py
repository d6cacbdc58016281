"""TG_PLAN in the firmware's loop (``firmware/tension_governor.py``): ``tests/data/short.toml``
(8 m/s, +5 m and 5 -> 7 deg at 2 s) flown in one process with ``lqi-split.parm`` (its
reference feed-forward) under ``tg_frac08.parm``. With the plan let through, the climb
is flown faster than with the margin's cap alone; the governor off, the plan changes
nothing, bit for bit."""

from pathlib import Path

import numpy as np

from firmware.parameters import read_parm
from plant_sim.scenario import load_scenario
from tools.experiments.run_metrics import read_truth
from tools.rig.closed_loop import run_in_process

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / "tests" / "data" / "short.toml"
LAYERS = ROOT / "tools/experiments/results/turbulence"


def _fly(values, out, **over):
    run_in_process(load_scenario(SHORT), {**values, **over}, out)
    return read_truth(out / "truth.csv")


def test_the_plan_flies_the_climb_and_is_nothing_without_the_governor(short_values, tmp_path):
    split = {
        **short_values,
        **read_parm(ROOT / "tools/design/results/compare/gains/lqi-split.parm"),
    }
    governed = {**split, **read_parm(LAYERS / "tg_frac08.parm")}
    capped = _fly(governed, tmp_path / "capped")
    planned = _fly(governed, tmp_path / "planned", TG_PLAN=1)
    alt = {k: -t["z"] for k, t in (("capped", capped), ("planned", planned))}
    # 8 s: the climb under way (the ramp eased in by CTL_ALT_ACC); with the plan's pay-out
    # let through, the shroud has climbed over 1.5 times as far as under the cap alone
    climb = {k: a[-1] - a[0] for k, a in alt.items()}
    assert climb["planned"] > 1.5 * climb["capped"] > 0.05, climb
    assert np.max(planned["ucmd_aft_stbd"]) > np.max(capped["ucmd_aft_stbd"]) + 0.05
    _fly(split, tmp_path / "free")
    _fly(split, tmp_path / "free_plan", TG_PLAN=1)
    same = [(tmp_path / k / "truth.csv").read_bytes() for k in ("free", "free_plan")]
    assert same[0] == same[1]
