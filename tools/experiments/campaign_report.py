"""The report of a campaign (``lta campaign``): ``report.md``, ``report.json`` and plots.

Success rate (with its 95 % Wilson interval), the distributions of settling time, altitude
excursion, peak and minimum tension and winch duty (table and histograms), the failure
reasons, the operating envelope (wind speed against altitude excursion and tension margin:
plots and a table per wind band), the errors, and the worst runs with the command that
re-runs each one. Everything is computed from ``runs.csv`` sorted by index, so the report
does not depend on the order in which the runs finished.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np

from tools.json_out import json_ready

DIST_METRICS = (
    ("settling_time_s", "settling time", "s"),
    ("altitude_excursion_m", "altitude excursion", "m"),
    ("tension_max_N", "peak tension", "N"),
    ("tension_min_N", "minimum tension", "N"),
    ("winch_duty", "winch duty", "-"),
    ("tension_margin_frac", "tension margin", "of WL"),
)
WIND_BANDS = (4.0, 8.0, 12.0, 16.0, 20.0, 25.0)
N_WORST = 10
REASONS = ("slack tether", "tension", "altitude excursion", "settling")


def cell_number(v: str) -> float:
    """A table cell as a number (NaN for an empty or non-numeric cell)."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def wind_band(w: float) -> int | None:
    """The index of the :data:`WIND_BANDS` band holding wind ``w`` (m/s; each band
    [a, b), the last [a, b]), or None outside them."""
    for j, (a, b) in enumerate(zip(WIND_BANDS[:-1], WIND_BANDS[1:], strict=True)):
        if a <= w < b or (b == WIND_BANDS[-1] and w == b):
            return j
    return None


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k / n."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def severity(r: dict, success: dict) -> float:
    """How bad a finished run was: the largest of excursion / band and peak tension /
    limit (1 is the success boundary); 2 more for a slack tether."""
    wl = cell_number(r["tension_max_N"]) + cell_number(r["tension_margin_N"])
    limit = success["max_tension_fraction"] * wl
    s = max(
        cell_number(r["altitude_excursion_m"]) / max(success["altitude_band"], 1e-9),
        cell_number(r["tension_max_N"]) / limit if limit > 0 else 0.0,
    )
    if r["slack"] == "true" and not success["allow_slack"]:
        s += 2.0
    return s


def _stats(x: np.ndarray) -> dict:
    fin = x[np.isfinite(x)]
    out = {"n": int(len(x)), "finite": int(len(fin)), "inf": int(np.isinf(x).sum())}
    if len(fin):
        out.update(
            mean=float(np.mean(fin)),
            min=float(np.min(fin)),
            p5=float(np.percentile(fin, 5)),
            p50=float(np.percentile(fin, 50)),
            p95=float(np.percentile(fin, 95)),
            max=float(np.max(fin)),
        )
    return out


def summarise(campaign, rows: list[dict], n: int, out: Path) -> dict:
    rows = [r for r in rows if int(r["index"]) < n]
    counts = Counter(r["status"] for r in rows)
    total = len(rows)
    ok = counts.get("ok", 0)
    flown = [r for r in rows if r["status"] != "error"]
    lo, hi = wilson(ok, total)
    dists = {
        k: _stats(np.array([cell_number(r[k]) for r in flown], float)) for k, _, _ in DIST_METRICS
    }
    reasons = Counter()
    for r in flown:
        for part in filter(None, r["reason"].split("; ")):
            kind = next((k for k in REASONS if part.startswith(k)), part)
            reasons[kind] += 1
    errors = Counter(r["error"].split(":")[0] for r in rows if r["status"] == "error")
    bands = []
    for j, (a, b) in enumerate(zip(WIND_BANDS[:-1], WIND_BANDS[1:], strict=True)):
        sel = [r for r in rows if wind_band(cell_number(r["wind_mps"])) == j]
        fl = [r for r in sel if r["status"] != "error"]
        exc = [cell_number(r["altitude_excursion_m"]) for r in fl]
        mar = [cell_number(r["tension_margin_frac"]) for r in fl]
        bands.append(
            {
                "wind_from": a,
                "wind_to": b,
                "runs": len(sel),
                "ok": sum(r["status"] == "ok" for r in sel),
                "errors": sum(r["status"] == "error" for r in sel),
                "max_excursion_m": max(exc, default=math.nan),
                "min_margin_frac": min(mar, default=math.nan),
            }
        )
    worst = sorted(flown, key=lambda r: (-severity(r, campaign.success), int(r["index"])))
    worst = [
        {
            "index": int(r["index"]),
            "status": r["status"],
            "severity": severity(r, campaign.success),
            "wind_mps": cell_number(r["wind_mps"]),
            "altitude_excursion_m": cell_number(r["altitude_excursion_m"]),
            "tension_max_N": cell_number(r["tension_max_N"]),
            "tension_min_N": cell_number(r["tension_min_N"]),
            "reason": r["reason"],
            "command": campaign.rerun_command(out, int(r["index"])),
        }
        for r in worst[:N_WORST]
    ]
    err_rows = [
        {
            "index": int(r["index"]),
            "wind_mps": cell_number(r["wind_mps"]),
            "error": r["error"],
            "command": campaign.rerun_command(out, int(r["index"])),
        }
        for r in rows
        if r["status"] == "error"
    ]
    return {
        "campaign": campaign.name,
        "file": campaign.path,
        "seed": campaign.seed,
        "runs": total,
        "requested": n,
        "ok": ok,
        "failed": counts.get("failed", 0),
        "error": counts.get("error", 0),
        "success_rate": ok / total if total else math.nan,
        "success_rate_95": [lo, hi],
        "success_rate_flown": ok / len(flown) if flown else math.nan,
        "success": campaign.success,
        "distributions": dists,
        "failure_reasons": dict(reasons),
        "error_kinds": dict(errors),
        "wind_bands": bands,
        "worst": worst,
        "errors": err_rows,
    }


def plot_report(rows: list[dict], out: Path, success: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    flown = [r for r in rows if r["status"] != "error"]
    colour = {"ok": "tab:green", "failed": "tab:red"}
    fig, ax = plt.subplots(2, 3, figsize=(13, 7))
    for a, (k, label, unit) in zip(ax.ravel(), DIST_METRICS, strict=True):
        x = np.array([cell_number(r[k]) for r in flown], float)
        fin = x[np.isfinite(x)]
        if len(fin):
            a.hist(fin, bins=min(30, max(5, len(fin) // 3)), color="tab:blue", alpha=0.8)
        n_inf = int(np.isinf(x).sum())
        a.set_title(f"{label}" + (f" ({n_inf} never settled)" if n_inf else ""), fontsize=10)
        a.set_xlabel(f"{label} [{unit}]")
        a.set_ylabel("runs")
        a.grid(alpha=0.3)
    fig.suptitle(f"distributions over {len(flown)} flown runs")
    fig.tight_layout()
    fig.savefig(out / "distributions.png", dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(1, 2, figsize=(13, 5))
    for status, c in colour.items():
        sel = [r for r in flown if r["status"] == status]
        w = [cell_number(r["wind_mps"]) for r in sel]
        ax[0].scatter(
            w, [cell_number(r["altitude_excursion_m"]) for r in sel], s=14, c=c, label=status
        )
        ax[1].scatter(
            w, [cell_number(r["tension_margin_frac"]) * 100 for r in sel], s=14, c=c, label=status
        )
    errs = [r for r in rows if r["status"] == "error"]
    if errs:
        for a in ax:
            a.scatter([cell_number(r["wind_mps"]) for r in errs], [0.0] * len(errs),
                      marker="x", c="k", label="error (did not fly)")  # fmt: skip
    ax[0].axhline(success["altitude_band"], color="grey", ls="--", lw=1, label="success band")
    ax[1].axhline((1 - success["max_tension_fraction"]) * 100, color="grey", ls="--", lw=1,
                  label="tension limit")  # fmt: skip
    ax[0].set_ylabel("altitude excursion from the target [m]")
    ax[1].set_ylabel("tension margin to the working load [%]")
    for a in ax:
        a.set_xlabel("mean wind at the reference height [m/s]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("operating envelope")
    fig.tight_layout()
    fig.savefig(out / "envelope.png", dpi=90)
    plt.close(fig)
    return ["distributions.png", "envelope.png"]


def _g(v, fmt="{:.2f}") -> str:
    if isinstance(v, float) and math.isnan(v):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return fmt.format(v)


def markdown(s: dict, plots: list[str]) -> str:
    L = [
        f"# Campaign {s['campaign']!r} (seed {s['seed']})",
        "",
        f"`{s['file']}`: {s['runs']} runs of {s['requested']} requested.",
        "",
        f"**Success: {s['ok']} of {s['runs']} ({100 * s['success_rate']:.1f} %, 95 % interval "
        f"{100 * s['success_rate_95'][0]:.1f} - {100 * s['success_rate_95'][1]:.1f} %)**; "
        f"failed {s['failed']}, errors (did not fly) {s['error']}; of the flown runs "
        f"{_g(100 * s['success_rate_flown'], '{:.1f}')} % succeeded.",
        "",
        "Success: no slack tether" + (" (allowed)" if s["success"]["allow_slack"] else "")
        + f", peak tension at most {s['success']['max_tension_fraction']:g} x the working load,"
        f" altitude within {s['success']['altitude_band']:g} m of the target from "
        f"{s['success']['evaluate_after']:g} s after the last set-point"
        + (f", settling within {s['success']['max_settling_time']:g} s"
           if math.isfinite(s["success"]["max_settling_time"]) else "") + ".",
        "",
        "## Distributions (flown runs)",
        "",
        "| metric | unit | mean | min | p5 | median | p95 | max | not finite |",
        "|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for k, label, unit in DIST_METRICS:
        d = s["distributions"][k]
        vals = [
            _g(d.get(q, math.nan), "{:.4g}") for q in ("mean", "min", "p5", "p50", "p95", "max")
        ]
        L.append(f"| {label} | {unit} | " + " | ".join(vals) + f" | {d['n'] - d['finite']} |")
    L += ["", "![distributions](distributions.png)", "", "## Operating envelope", ""]
    L += [
        "| wind [m/s] | runs | ok | errors | success | max excursion [m] | min margin [% WL] |",
        "|---|---|---|---|---|---|---|",
    ]
    for b in s["wind_bands"]:
        rate = _g(100 * b["ok"] / b["runs"], "{:.0f} %") if b["runs"] else "-"
        L.append(
            f"| {b['wind_from']:g} - {b['wind_to']:g} | {b['runs']} | {b['ok']} | {b['errors']} | "
            f"{rate} | {_g(b['max_excursion_m'])} | {_g(100 * b['min_margin_frac'], '{:.1f}')} |"
        )
    L += ["", "![envelope](envelope.png)", "", "## Failure reasons", ""]
    if s["failure_reasons"]:
        L += ["| reason | runs |", "|---|---|"]
        L += [f"| {k} | {v} |" for k, v in sorted(s["failure_reasons"].items())]
    else:
        L.append("None.")
    L += ["", f"## Worst runs (the {len(s['worst'])} closest to or beyond the limits)", ""]
    L += [
        "| run | status | wind [m/s] | excursion [m] | peak tension [N] | min tension [N] | "
        "why | re-run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for w in s["worst"]:
        L.append(
            f"| {w['index']} | {w['status']} | {w['wind_mps']:.1f} | "
            f"{_g(w['altitude_excursion_m'])} | {_g(w['tension_max_N'], '{:.0f}')} | "
            f"{_g(w['tension_min_N'], '{:.0f}')} | {w['reason'] or '-'} | `{w['command']}` |"
        )
    L += ["", "## Errors (runs that raised)", ""]
    if s["errors"]:
        L += ["| run | wind [m/s] | error | re-run |", "|---|---|---|---|"]
        for e in s["errors"]:
            L.append(
                f"| {e['index']} | {e['wind_mps']:.1f} | {e['error'].replace('|', '/')} | "
                f"`{e['command']}` |"
            )
    else:
        L.append("None.")
    L.append("")
    return "\n".join(L)


def write_report(campaign, out: Path, n: int, rows: list[dict]) -> dict:
    """Write ``report.md``, ``report.json`` and the plots of the first ``n`` runs of
    ``rows`` (the campaign's table); returns the summary."""
    out = Path(out)
    s = summarise(campaign, rows, n, out)
    rows = [r for r in rows if int(r["index"]) < n]
    plots = plot_report(rows, out, campaign.success) if rows else []
    s["plots"] = plots
    (out / "report.json").write_text(json.dumps(json_ready(s), indent=2) + "\n")
    (out / "report.md").write_text(markdown(s, plots))
    return s
