"""``lta tune-split``: the search that found :data:`tools.design.envelope_design.SPLIT_TUNING`.

Per wind speed, ``lqi-split`` (its three pitch layers at that wind) is designed over a grid
of multipliers on the current row of the table: alpha x ``--alpha``, the altitude integral
scale x ``--alt-int`` and the pitch one x ``--pitch-int`` (a larger scale is a weaker
integral: the scales multiply the Bryson integral limits), and each candidate flies
``lta paper``'s step test on the nonlinear plant with the firmware's discrete loop
(:func:`tools.design.paper.run_wind`). The table lists every candidate with its settling,
overshoot and recovery, and the verdict against the targets; the pick is the candidate that
meets them with the least change from the current row (the sum of |log multiplier|), or
none. One line of progress per candidate on stderr; ``tune_split.md`` / ``.json`` in
``--out``.

Examples
--------
lta tune-split --winds 15 --out out/tune15
lta tune-split --winds 4 --pitch-int 0.12 0.25 0.5 --out out/tune4
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import math
import sys
import time
from pathlib import Path

from tools.cli_args import positive_float
from tools.design.envelope_design import SPLIT_ALT_ACC
from tools.json_out import json_ready

MULTIPLIERS = (0.5, 1.0, 2.0)  # integral scales
ALPHA_MULTIPLIERS = (1.0, 1.3, 1.7)


def candidates(alpha=ALPHA_MULTIPLIERS, alt_int=MULTIPLIERS, pitch_int=MULTIPLIERS):
    """The grid of (alpha, altitude integral, pitch integral) multipliers."""
    return list(itertools.product(alpha, alt_int, pitch_int))


def change(mult) -> float:
    """The distance of a candidate from the current row: sum of |ln multiplier|."""
    return float(sum(abs(math.log(m)) for m in mult))


def evaluate(vehicle, wind: float, mult, setpoint_path: str = "step",
             alt_accel: float = SPLIT_ALT_ACC, split_table=None,
             layers: dict | None = None) -> dict:  # fmt: skip
    """One candidate at one wind: its design's step test (settling, overshoot, recovery
    per output, the verdict and the failures); ``setpoint_path`` "firmware": the steps
    flown through the set-point path the design is flown with (its CTL_ALT_ACC
    ``alt_accel``, with the parameter ``layers`` over it at this wind, as
    ``lta compare-designs --params`` flies them)."""
    from tools.design.envelope_design import (
        build_envelope_schedule,
        flight_settings,
        split_tuning,
    )
    from tools.design.nonlinear_check import SetpointPath
    from tools.design.paper import run_wind

    base = split_tuning(wind, split_table)  # the multipliers' row (None: bat35's table)
    fa, fz, fp = mult
    imax = dict(base["integral_max"])
    imax["altitude"] *= fz
    imax["pitch"] *= fp
    s = build_envelope_schedule(vehicle, [wind], "lqi-split", alpha=base["alpha"] * fa,
                                integral_max=imax, split_table=split_table)  # fmt: skip
    settings = {**flight_settings(s[0], alt_accel), **(layers or {})}
    path = (SetpointPath.from_params(settings, wind)
            if setpoint_path == "firmware" else None)  # fmt: skip
    r = run_wind(wind, s, vehicle, setpoint_path=path)
    m = r["nonlinear"]
    return {
        "wind_mps": wind, "alpha_x": fa, "alt_int_x": fz, "pitch_int_x": fp,
        "alpha": base["alpha"] * fa, "pass": bool(r["pass"]), "failures": r["failures"],
        "settling_s": [m["altitude"]["settling_time"], m["pitch"]["settling_time"]],
        "overshoot_pct": [100 * m["altitude"]["overshoot"], 100 * m["pitch"]["overshoot"]],
        "recovery_s": [m["recovery"]["altitude_s"], m["recovery"]["pitch_s"]],
        "change": change(mult),
    }  # fmt: skip


def search(vehicle, winds, grid, progress=None, setpoint_path: str = "step",
           alt_accel: float = SPLIT_ALT_ACC, split_table=None,
           layers: dict | None = None) -> dict[float, dict]:  # fmt: skip
    """Every candidate of ``grid`` at every wind; per wind the rows and the pick."""
    out = {}
    n = len(grid) * len(winds)
    k = 0
    for w in winds:
        rows = []
        for mult in grid:
            rows.append(
                evaluate(vehicle, float(w), mult, setpoint_path, alt_accel, split_table, layers)
            )
            k += 1
            if progress:
                progress(k, n, rows[-1])
        ok = [r for r in rows if r["pass"]]
        out[float(w)] = {"rows": rows, "pick": min(ok, key=lambda r: r["change"]) if ok else None}
    return out


def format_table(result: dict[float, dict]) -> str:
    head = ("| wind m/s | alpha x | alt int x | pitch int x | settling s (alt/pitch) | "
            "overshoot % | recovery s | targets |\n" + "|---" * 8 + "|\n")  # fmt: skip
    lines = []
    for w, e in result.items():
        for r in e["rows"]:
            mark = " (pick)" if r is e["pick"] else ""
            lines.append(
                f"| {w:g} | {r['alpha_x']:g} | {r['alt_int_x']:g} | {r['pitch_int_x']:g} | "
                f"{r['settling_s'][0]:.1f} / {r['settling_s'][1]:.1f} | "
                f"{r['overshoot_pct'][0]:.1f} / {r['overshoot_pct'][1]:.1f} | "
                f"{r['recovery_s'][0]:.0f} / {r['recovery_s'][1]:.0f} | "
                f"{'PASS' if r['pass'] else 'FAIL'}{mark} |")  # fmt: skip
    return head + "\n".join(lines) + "\n"


def run(args) -> int:
    from firmware.parameters import read_layers
    from plant_sim.vehicle import load_vehicle
    from tools.design.compare_designs import check_winds

    winds = check_winds(args.winds, "--winds")
    vehicle = load_vehicle(args.vehicle)
    grid = candidates(args.alpha, args.alt_int, args.pitch_int)
    t0 = time.perf_counter()
    logging.getLogger("schedule").setLevel(logging.ERROR)  # the roll notes, once per design

    def progress(k, n, r):
        print(f"  [{k}/{n}] {r['wind_mps']:g} m/s alpha x{r['alpha_x']:g} alt int "
              f"x{r['alt_int_x']:g} pitch int x{r['pitch_int_x']:g}: "
              f"{'PASS' if r['pass'] else 'FAIL'} ({time.perf_counter() - t0:.0f} s)",
              file=sys.stderr, flush=True)  # fmt: skip

    from tools.design.envelope_design import load_split_tuning

    table = load_split_tuning(args.split_tuning) if args.split_tuning else None
    layers = read_layers(args.params, require=False) if args.params else {}
    result = search(vehicle, winds, grid, progress, args.setpoint_path, args.alt_acc, table, layers)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = "# lta tune-split\n\n" + format_table(result)
    (out / "tune_split.md").write_text(text)
    (out / "tune_split.json").write_text(json.dumps(json_ready(
        {str(w): e for w, e in result.items()}), indent=1))  # fmt: skip
    print(text)
    for w, e in result.items():
        p = e["pick"]
        print(f"{w:g} m/s: " + ("no candidate meets the targets" if p is None else
              f"pick alpha x{p['alpha_x']:g}, alt int x{p['alt_int_x']:g}, pitch int "
              f"x{p['pitch_int_x']:g}"))  # fmt: skip
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    from tools.design.design_cli import add_split_arguments

    p = subparsers.add_parser("tune-split", help="the lqi-split tuning search (step test)",
                              description=__doc__.splitlines()[0])  # fmt: skip
    p.add_argument("--winds", type=positive_float, nargs="+", required=True,
                   help="wind speeds, m/s (4-25)")  # fmt: skip
    p.add_argument("--alpha", type=positive_float, nargs="+", default=list(ALPHA_MULTIPLIERS),
                   help="alpha multipliers")  # fmt: skip
    p.add_argument("--alt-int", type=positive_float, nargs="+", default=list(MULTIPLIERS),
                   help="altitude integral scale multipliers (larger: weaker)")  # fmt: skip
    p.add_argument("--pitch-int", type=positive_float, nargs="+", default=list(MULTIPLIERS),
                   help="pitch integral scale multipliers (larger: weaker)")  # fmt: skip
    p.add_argument("--vehicle", default=None, help="vehicle TOML file (default: bat35)")
    add_split_arguments(p, setpoint_path=True)
    p.add_argument("--params", action="append", default=None, metavar="FILE",
                   help="a .parm layer over the flight settings (repeatable), as "
                        "lta compare-designs --params: the firmware path's shaping "
                        "(e.g. CTL_*_HW) at each wind")  # fmt: skip
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.set_defaults(func=run)
    return p


__all__ = ["add_parser", "candidates", "change", "evaluate", "format_table", "search"]
