"""``lta campaign-compare``: campaigns of one file flown by different firmware, run for run.

A campaign (``lta campaign``) draws each run's wind, faults and vehicle from its seed and
index alone, so two campaigns of the same file and seed fly the same conditions, whatever
firmware parameters each was given. This compares them on those paired runs:

* the success rate of each, with its 95 % Wilson interval, and per wind band; and how
  many runs each lost (the altitude more than ``DEPARTED_ALT_M``, the turbulence sweep's
  departure, from the target after the settling allowance), since a run fails the
  campaign's success as well for a 3 m excursion in a gust as for a shroud on the ground;
* the paired counts (a run one passes and the other fails), with McNemar's exact test:
  on paired runs the question is not how far the two rates are apart but how often the
  designs disagree, and which way;
* the failure reasons of each;
* where each fails, against every input the campaign draws (the vehicle's numbers, the
  turbulence, the shear): the success rate in the lower and upper half of the input's
  drawn values, so that an input a design is fragile to stands out.

* with ``--vehicles DIR`` (a campaign's ``vehicles/``, the true vehicle of each run): each
  run's vehicle classed by how fast its motion diverges with the lines held
  (:func:`lines_held_growth`: the largest real part of the plant's linearisation at the
  run's wind, 150 m and 10 deg), and each design's success and losses per class: a vehicle
  no more divergent than the nominal is one the controller should fly; one diverging at
  0.5 /s is one no winch with a 0.8 s lag holds.

It writes ``compare.md``, ``compare.json`` and ``compare.png`` (success per wind band, with
the intervals). Campaigns whose draws differ are refused: the comparison would not be run
for run.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from tools.cli_args import UsageError
from tools.experiments.campaign import METRIC_COLUMNS, RUNS_CSV, WALL_COLUMN, load_table
from tools.experiments.campaign_report import REASONS, WIND_BANDS, cell_number, wilson, wind_band
from tools.experiments.turbulence import DEPARTED_ALT_M
from tools.json_out import json_ready

#: the columns of a campaign's table that are not its run's draws (the draws are the rest:
#: the campaign's own input columns, which depend on its file)
NOT_DRAWN = ("index", *METRIC_COLUMNS, WALL_COLUMN)
#: the classes of :func:`lines_held_growth` (1/s, upper bounds; the nominal bat35 is at
#: +0.01 to +0.044 /s over 4-25 m/s)
GROWTH_CLASSES = (0.05, 0.2, 0.5, math.inf)
#: the trim each run's vehicle is classed at (m, deg): the design altitude and pitch
GROWTH_TRIM = (150.0, 10.0)


class CompareError(UsageError):
    """Campaigns that cannot be compared run for run (one line, exit 2)."""


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value of ``b`` runs only the first design passes and
    ``c`` only the second: the binomial test of b against Binomial(b + c, 1/2)."""
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def load_paired(named: dict[str, Path]) -> tuple[list[int], dict[str, dict[int, dict]]]:
    """The runs every campaign in ``named`` (name -> its ``--out``) has finished, by
    index, after checking that each run's draws are the same in every campaign."""
    tables = {}
    for name, out in named.items():
        path = Path(out) / RUNS_CSV
        if not path.is_file():
            raise CompareError(f"{name}: {path} not found (expected an lta campaign --out)")
        _, rows = load_table(out)
        tables[name] = {int(r["index"]): r for r in rows}
    common = sorted(set.intersection(*(set(t) for t in tables.values())))
    if not common:
        raise CompareError("the campaigns have no finished run in common")
    first, *rest = named
    ref = tables[first]
    cols = drawn_columns(ref[common[0]])
    for name in rest:
        for i in common:
            for c in cols:
                if tables[name][i].get(c) != ref[i][c]:
                    raise CompareError(
                        f"{name}: run {i} drew {c} = {tables[name][i].get(c)!r}, {first} "
                        f"{ref[i][c]!r}: not the same campaign file and seed"
                    )
    return common, tables


def _rate(ok: int, n: int) -> dict:
    lo, hi = wilson(ok, n)
    return {"ok": ok, "runs": n, "rate": ok / n if n else math.nan, "rate_95": [lo, hi]}


def drawn_columns(row: dict) -> list[str]:
    """The columns of a table row that hold its run's draws."""
    return [c for c in row if c not in NOT_DRAWN]


def _lost(row: dict) -> bool:
    """Whether a run was lost: its altitude excursion beyond :data:`DEPARTED_ALT_M`."""
    return cell_number(row.get("altitude_excursion_m")) > DEPARTED_ALT_M


def compare(named: dict[str, Path], vehicles: Path | None = None) -> dict:
    """The comparison of the campaigns ``named`` (name -> ``--out``), in that order; with
    ``vehicles`` (a campaign's ``vehicles/``) the runs classed by their true vehicle's
    :func:`lines_held_growth` too (``growth_classes``)."""
    if len(named) < 2:
        raise CompareError("expected at least two campaigns, NAME=DIR each")
    index, tables = load_paired(named)
    ref = tables[next(iter(named))]
    ok = {n: {i: t[i]["status"] == "ok" for i in index} for n, t in tables.items()}
    out = {
        "runs": len(index),
        "designs": list(named),
        "dirs": {n: str(d) for n, d in named.items()},
    }
    out["success"] = {n: _rate(sum(ok[n].values()), len(index)) for n in named}
    lost = {n: {i: _lost(t[i]) for i in index} for n, t in tables.items()}
    out["lost"] = {n: _rate(sum(lost[n].values()), len(index)) for n in named}
    bands = []
    for j, (a, b) in enumerate(zip(WIND_BANDS[:-1], WIND_BANDS[1:], strict=True)):
        sel = [i for i in index if wind_band(cell_number(ref[i]["wind_mps"])) == j]
        bands.append(
            {
                "wind_from": a,
                "wind_to": b,
                "runs": len(sel),
                **{n: _rate(sum(ok[n][i] for i in sel), len(sel)) for n in named},
                "lost": {n: sum(lost[n][i] for i in sel) for n in named},
            }
        )
    out["wind_bands"] = bands
    names = list(named)
    pairs = []
    for x in range(len(names)):
        for y in range(x + 1, len(names)):
            a, b = names[x], names[y]
            only_a = sum(ok[a][i] and not ok[b][i] for i in index)
            only_b = sum(ok[b][i] and not ok[a][i] for i in index)
            both = sum(ok[a][i] and ok[b][i] for i in index)
            pairs.append({"a": a, "b": b, "both_ok": both, "only_a_ok": only_a,
                          "only_b_ok": only_b, "both_failed": len(index) - both - only_a - only_b,
                          "mcnemar_p": mcnemar_exact(only_a, only_b)})  # fmt: skip
    out["pairs"] = pairs
    reasons = {}
    for n, t in tables.items():
        counts = dict.fromkeys(REASONS, 0)
        for i in index:
            for part in filter(None, t[i]["reason"].split("; ")):
                kind = next((k for k in REASONS if part.startswith(k)), None)
                if kind is not None:
                    counts[kind] += 1
        reasons[n] = counts
    out["failure_reasons"] = reasons
    inputs = [c for c in drawn_columns(ref[index[0]]) if c != "seed"]
    halves = []
    for c in inputs:
        vals = np.array([cell_number(ref[i][c]) for i in index])
        if not np.all(np.isfinite(vals)) or np.ptp(vals) == 0:
            continue
        median = float(np.median(vals))
        low = [i for i, v in zip(index, vals, strict=True) if v <= median]
        high = [i for i, v in zip(index, vals, strict=True) if v > median]
        halves.append({"input": c, "median": median, "low": [float(vals.min()), median],
                       "high": [median, float(vals.max())],
                       **{n: {"low": _rate(sum(ok[n][i] for i in low), len(low)),
                              "high": _rate(sum(ok[n][i] for i in high), len(high))}
                          for n in named}})  # fmt: skip
    out["input_halves"] = halves
    if vehicles is not None:
        out["growth_classes"] = growth_classes(tables, index, Path(vehicles))
    return out


def lines_held_growth(
    vehicle, wind: float, altitude: float = GROWTH_TRIM[0], pitch_deg: float = GROWTH_TRIM[1]
) -> float | None:
    """The fastest growth (1/s; negative: every mode decays) of the plant linearised at the
    trim, the winch commands zero (the lines held): None where there is no trim."""  # fmt: skip
    from plant_sim.errors import TrimError
    from plant_sim.trim import trim
    from tools.design.linearise import linearise
    from tools.design.multi_model import growth_rate

    try:
        lin = linearise(trim(vehicle, float(wind), altitude, math.radians(pitch_deg)))
    except TrimError:
        return None
    return growth_rate(lin)


def growth_classes(tables: dict, index: list[int], vehicles: Path) -> list[dict]:
    """Each design's success and losses (``tables``: name -> run -> row, the first the
    reference for the winds) per class of :func:`lines_held_growth` of the runs' true
    vehicles (``vehicles/run_NNNNN.toml``)."""
    from plant_sim.vehicle import load_vehicle

    ref = next(iter(tables.values()))
    growth = {}
    for i in index:
        path = Path(vehicles) / f"run_{i:05d}.toml"
        if not path.is_file():
            raise CompareError(f"--vehicles: {path} not found (expected a campaign's vehicles/)")
        growth[i] = lines_held_growth(load_vehicle(path), float(ref[i]["wind_mps"]))
    out, lo = [], -math.inf
    for hi in (*GROWTH_CLASSES, None):
        if hi is None:
            sel = [i for i in index if growth[i] is None]
        else:
            sel = [i for i in index if growth[i] is not None and lo < growth[i] <= hi]
        row = {"growth_from": lo if hi is not None else None, "growth_to": hi, "runs": len(sel)}
        for n, t in tables.items():
            row[n] = {"ok": sum(t[i]["status"] == "ok" for i in sel),
                      "lost": sum(_lost(t[i]) for i in sel)}  # fmt: skip
        out.append(row)
        if hi is not None:
            lo = hi
    return out


def _pct(r: dict) -> str:
    if not r["runs"]:
        return "-"
    lo, hi = r["rate_95"]
    return f"{100 * r['rate']:.0f} % ({100 * lo:.0f}-{100 * hi:.0f})"


def markdown(s: dict, command: str) -> str:
    """``compare.md`` of :func:`compare`'s result."""
    names = s["designs"]
    L = [f"# Campaigns compared run for run ({s['runs']} paired runs)", "",
         "Each run's wind, faults and vehicle are the same in every column (the same file and "
         "seed); only the firmware's parameters differ. Success rates with their 95 % Wilson "
         f"interval. Lost: the altitude more than {DEPARTED_ALT_M:g} m from the target after "
         "the settling allowance.", "",
         "| design | campaign | success | lost |", "|---|---|---|---|"]  # fmt: skip
    L += [f"| {n} | `{s['dirs'][n]}` | **{_pct(s['success'][n])}** | {_pct(s['lost'][n])} |"
          for n in names]  # fmt: skip
    L += ["", "## Per wind band (success; runs lost)", "",
          "| wind [m/s] | runs | " + " | ".join(names) + " |",
          "|---|---|" + "---|" * len(names)]  # fmt: skip
    for b in s["wind_bands"]:
        L.append(f"| {b['wind_from']:g} - {b['wind_to']:g} | {b['runs']} | "
                 + " | ".join(f"{_pct(b[n])}; {b['lost'][n]}" for n in names) + " |")  # fmt: skip
    L += ["", "![success per wind band](compare.png)", "", "## Run for run", "",
          "| A | B | both ok | only A ok | only B ok | both failed | McNemar exact p |",
          "|---|---|---|---|---|---|---|"]  # fmt: skip
    for p in s["pairs"]:
        L.append(f"| {p['a']} | {p['b']} | {p['both_ok']} | {p['only_a_ok']} | "
                 f"{p['only_b_ok']} | {p['both_failed']} | {p['mcnemar_p']:.2g} |")  # fmt: skip
    L += ["", "## Failure reasons (a run may have several)", "",
          "| reason | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]  # fmt: skip
    for k in REASONS:
        L.append(f"| {k} | " + " | ".join(str(s["failure_reasons"][n][k]) for n in names) + " |")
    L += ["", "## Where each fails: success in the lower and upper half of each drawn input",
          "", "| input | lower half | upper half | "
          + " | ".join(f"{n} low / high" for n in names) + " |",
          "|---|---|---|" + "---|" * len(names)]  # fmt: skip
    for h in s["input_halves"]:
        cells = []
        for n in names:
            lo, hi = h[n]["low"], h[n]["high"]
            cells.append(f"{100 * lo['rate']:.0f} / {100 * hi['rate']:.0f} %")
        L.append(
            f"| {h['input']} | {h['low'][0]:.4g} - {h['low'][1]:.4g} | "
            f"{h['high'][0]:.4g} - {h['high'][1]:.4g} | " + " | ".join(cells) + " |"
        )
    if s.get("growth_classes"):
        L += ["", "## By the true vehicle's divergence with the lines held "
              f"(at the run's wind, {GROWTH_TRIM[0]:g} m, {GROWTH_TRIM[1]:g} deg)", "",
              "| growth [1/s] | runs | " + " | ".join(f"{n} ok / lost" for n in names) + " |",
              "|---|---|" + "---|" * len(names)]  # fmt: skip
        for g in s["growth_classes"]:
            if g["growth_to"] is None:
                label = "no trim"
            elif g["growth_from"] == -math.inf:
                label = f"<= {g['growth_to']:g}"
            else:
                label = f"{g['growth_from']:g} - {g['growth_to']:g}"
            L.append(
                f"| {label} | {g['runs']} | "
                + " | ".join(f"{g[n]['ok']} / {g[n]['lost']}" for n in names)
                + " |"
            )
    L += ["", f"Made by `{command}`", ""]
    return "\n".join(L)


def plot(s: dict, path: Path) -> None:
    """Success per wind band of each design, with the 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = s["designs"]
    bands = [b for b in s["wind_bands"] if b["runs"]]
    x = np.arange(len(bands))
    width = 0.8 / len(names)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for k, n in enumerate(names):
        rate = np.array([100 * b[n]["rate"] for b in bands])
        lo = np.array([100 * b[n]["rate_95"][0] for b in bands])
        hi = np.array([100 * b[n]["rate_95"][1] for b in bands])
        ax.bar(x + (k - (len(names) - 1) / 2) * width, rate, width, yerr=[rate - lo, hi - rate],
               capsize=3, label=f"{n} ({100 * s['success'][n]['rate']:.0f} % overall)")  # fmt: skip
    ax.set_xticks(x, [f"{b['wind_from']:g}-{b['wind_to']:g}\n({b['runs']} runs)" for b in bands])
    ax.set_xlabel("mean wind at the reference height [m/s]")
    ax.set_ylabel("runs that succeeded [%]")
    ax.set_ylim(0, 105)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(f"the same {s['runs']} runs, flown by each design")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _named(text: str) -> tuple[str, Path]:
    name, sep, d = text.partition("=")
    if not sep or not name or not d:
        raise argparse.ArgumentTypeError(f"expected NAME=DIR, got {text!r}")
    return name, Path(d)


def _handler(args) -> int:
    named = dict(args.campaigns)
    if len(named) != len(args.campaigns):
        raise CompareError("each campaign needs its own NAME")
    s = compare(named, args.vehicles)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "lta campaign-compare " + " ".join(f"{n}={d}" for n, d in named.items())
    if args.vehicles:
        command += f" --vehicles {args.vehicles}"
    command += f" --out {args.out}"
    (out / "compare.json").write_text(json.dumps(json_ready(s), indent=2) + "\n")
    (out / "compare.md").write_text(markdown(s, command))
    plot(s, out / "compare.png")
    for n in named:
        print(f"  {n:12s} {_pct(s['success'][n])}")
    print(f"  wrote {out / 'compare.md'}, compare.json, compare.png")
    return 0


def add_parser(subparsers):
    p = subparsers.add_parser(
        "campaign-compare",
        help="campaigns of one file and seed, flown by different firmware, compared run for run",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("campaigns", nargs="+", type=_named, metavar="NAME=DIR",
                   help="a campaign's --out, named; at least two")  # fmt: skip
    p.add_argument("--vehicles", default=None,
                   help="a campaign's vehicles/ (each run's true vehicle): class the runs by "
                   "its divergence with the lines held")  # fmt: skip
    p.add_argument("--out", required=True, help="where compare.md / .json / .png go")
    p.set_defaults(func=_handler)


__all__ = ["CompareError", "add_parser", "compare", "growth_classes", "lines_held_growth",
           "load_paired", "markdown", "mcnemar_exact"]  # fmt: skip
