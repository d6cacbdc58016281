"""Prediction models for the firmware's predictive command governor
(:mod:`firmware.predictive_governor`): the linear plant about trims over wind, written as
``PGM<k>_*`` parameters.

Each point is the plant linearised by :func:`tools.design.linearise.linearise` (A, B), with
two more columns of the same central differences: the mean wind's (B_w, per m/s of the
model's ``WIND_MEAN`` input) and the three tether tensions' gradient (G, N per state unit,
:func:`plant_sim.dynamics.loads_report`). The governor anchors its tension prediction at the
load cells, so only G is needed, not the trim tension.

Subcommand (registered by :func:`add_parser`)::

    lta prediction-model --winds 20,22.5,25 --pitch 7 --out FILE.parm [--vehicle FILE]
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from firmware.parameters import write_parm
from firmware.predictive_governor import MAX_MODEL_POINTS, model_names
from plant_sim.dynamics import loads_report
from plant_sim.errors import PlantError
from plant_sim.state import N_STATE
from plant_sim.trim import trim
from plant_sim.vehicle import load_vehicle
from tools.design.linearise import default_steps, linearise, wind_input


def tension_gradient(tr) -> np.ndarray:
    """d(tension)/dx at the trim (3, 18), by central differences with the linearisation's
    steps."""
    steps = default_steps()
    g = np.empty((3, N_STATE))
    for j in range(N_STATE):
        xp, xm = np.array(tr.state, float), np.array(tr.state, float)
        xp[j] += steps[j]
        xm[j] -= steps[j]
        tp = loads_report(xp, tr.wind, tr.params)["tension"]
        tm = loads_report(xm, tr.wind, tr.params)["tension"]
        g[:, j] = (tp - tm) / (2.0 * steps[j])
    return g


def model_params(vehicle, winds, pitch_deg: float, altitude: float = 150.0) -> dict[str, float]:
    """The ``PGM_*`` parameters of the points at ``winds`` (m/s) and ``pitch_deg``."""
    winds = [float(w) for w in winds]
    if not 1 <= len(winds) <= MAX_MODEL_POINTS:
        raise ValueError(f"--winds: expected 1 to {MAX_MODEL_POINTS} wind speeds, got {len(winds)}")
    out: dict[str, float] = {"PGM_COUNT": len(winds)}
    for k, w in enumerate(winds):
        tr = trim(vehicle, w, altitude, math.radians(pitch_deg))
        lin = linearise(tr)
        names = model_names(k)
        values = {
            "wind": [w],
            "A": lin.A.ravel(),
            "B": lin.B.ravel(),
            "BW": wind_input(tr),
            "G": tension_gradient(tr).ravel(),
        }
        for key, vals in values.items():
            out.update({n: float(v) for n, v in zip(names[key], vals, strict=True)})
    return out


def add_parser(sub) -> None:
    p = sub.add_parser("prediction-model", help="linear models for the predictive governor (PGM_*)")
    p.add_argument("--winds", required=True, help="comma-separated wind speeds, m/s (1 to 3)")
    p.add_argument("--pitch", type=float, default=7.0, help="trim pitch, deg (default 7)")
    p.add_argument("--altitude", type=float, default=150.0, help="trim altitude, m")
    p.add_argument("--vehicle", default=None, help="vehicle file (default: the default vehicle)")
    p.add_argument("--out", required=True, help="the .parm file to write")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        winds = [float(s) for s in args.winds.split(",") if s.strip()]
    except ValueError:
        print(f"lta prediction-model: --winds: expected numbers, got {args.winds!r}",
              file=sys.stderr)  # fmt: skip
        return 2
    try:
        vehicle = load_vehicle(args.vehicle) if args.vehicle else load_vehicle()
        values = model_params(vehicle, winds, args.pitch, args.altitude)
    except (ValueError, PlantError) as exc:
        print(f"lta prediction-model: {exc}", file=sys.stderr)
        return 2
    header = (f"lta prediction-model: linear plant at {args.winds} m/s, {args.pitch:g} deg, "
              f"{args.altitude:g} m (firmware/predictive_governor.py)")  # fmt: skip
    write_parm(args.out, values, header)
    print(f"wrote {args.out}: {int(values['PGM_COUNT'])} model points")
    return 0


__all__ = ["add_parser", "model_params", "run", "tension_gradient", "wind_input"]
