"""Gain schedule: the controller's gains and trim per wind speed, interpolated by the
measured wind.

Each schedule point p (``SCH<p>_*`` parameters, made offline by ``lta design``) holds the
wind speed, the discrete LQR gain K (3x18), the PI gains Kp and Ki (3x3: altitude, pitch,
roll; a two-output design leaves the roll column zero) and the trim state x0 (18). Between
points every entry is interpolated linearly in wind speed; outside the table the nearest
point is used (the envelope failsafe acts beyond it).

:meth:`GainSchedule.x0_slope` gives d x0 / d w, the slope of the trim between the points
around a wind (the secant of the piecewise-linear table, zero outside it, where x0 is held):
the wind feed-forward of :mod:`firmware.controller` (``Kw = f Kd dx0/dw``) is made from it
and from the gains in force, so the feed-forward needs no parameters of its own per point.
"""

from __future__ import annotations

import numpy as np

from .parameters import N_OUT, N_STATE, N_WINCH, reference_names, schedule_names


class GainSchedule:
    """The schedule of ``SCH_COUNT`` points: over wind speed, or over wind speed and pitch
    set-point when the points carry more than one ``SCH<p>_PITCH`` (layers, one per pitch;
    see :meth:`at`)."""

    def __init__(self, params):
        n = int(params["SCH_COUNT"])
        if n < 1:
            raise ValueError("SCH_COUNT is 0: load a gains.parm made by `lta design` first")
        pts = []
        for p in range(n):
            names = schedule_names(p)
            try:
                pitch = float(params[names["pitch"][0]])
            except KeyError:  # a schedule written before the pitch axis: one layer
                pitch = 0.0
            pts.append(
                (
                    params[names["wind"][0]],
                    np.array([params[k] for k in names["K"]]).reshape(N_WINCH, N_STATE),
                    np.array([params[k] for k in names["KP"]]).reshape(N_WINCH, N_OUT),
                    np.array([params[k] for k in names["KI"]]).reshape(N_WINCH, N_OUT),
                    np.array([params[k] for k in names["X0"]]),
                    pitch,
                    *_reference_gains(params, p),
                )
            )
        pitches = sorted(set(t[5] for t in pts))
        self.pitch = np.radians(np.array(pitches))  # rad, the layers' pitch set-points
        self.layers = []
        for pv in pitches:
            lay = sorted((t for t in pts if t[5] == pv), key=lambda t: t[0])
            ws = [t[0] for t in lay]
            if len(set(ws)) != len(ws):
                raise ValueError(f"two schedule points at {ws[0]:g} m/s and {pv:g} deg pitch")
            self.layers.append(_Layer(lay))
        # the lowest layer's table (the whole table of a schedule over wind alone)
        first = self.layers[0]
        self.wind, self.K, self.KP, self.KI, self.X0 = (first.wind, first.K, first.KP,
                                                         first.KI, first.X0)  # fmt: skip

    def _pitch_blend(self, pitch):
        """(i, j, f): the layers around a pitch (rad) and the weight of the upper one
        (clamped to the table; None, one layer, or a pitch outside it: the nearest)."""
        pv = self.pitch
        if len(pv) == 1 or pitch is None or pitch <= pv[0]:
            return 0, 0, 0.0
        if pitch >= pv[-1]:
            return len(pv) - 1, len(pv) - 1, 0.0
        i = int(np.searchsorted(pv, pitch) - 1)
        return i, i + 1, float((pitch - pv[i]) / (pv[i + 1] - pv[i]))

    def at(self, wind: float, pitch: float | None = None):
        """(K, Kp, Ki, x0) at a wind speed (m/s) and, with layers, a pitch set-point (rad):
        linear in wind within each layer, then linear in pitch between the two layers
        around it (bilinear on a grid). One layer: the wind interpolation alone."""
        return self._blend(pitch, lambda layer: layer.at(wind))

    def reference_gains(self, wind: float, pitch: float | None = None):
        """(KA, KV), each (3, 3), the reference feed-forward's gains at a wind speed (m/s)
        and pitch set-point (rad), interpolated as :meth:`at` interpolates the gains; zero
        where the schedule carries none (``SCH<p>_KA*``, ``SCH<p>_KV*``, optional)."""
        return self._blend(pitch, lambda layer: layer.reference_gains(wind))

    def _blend(self, pitch, of_layer):
        """``of_layer(layer)`` (a tuple of arrays) linear in pitch between the two layers
        around ``pitch`` (the nearest outside them; one layer: its own)."""
        i, j, f = self._pitch_blend(pitch)
        lo = of_layer(self.layers[i])
        if f == 0.0:
            return lo
        hi = of_layer(self.layers[j])
        return tuple((1.0 - f) * a + f * b for a, b in zip(lo, hi, strict=True))

    def x0_slope(self, wind: float, pitch: float | None = None) -> np.ndarray:
        """d x0 / d w (N,) at a wind speed (m/s) (and pitch set-point, rad): the secant of
        the trim between the points around it, blended between layers as :meth:`at`;
        zero with one point or outside the table (x0 is held there)."""
        i, j, f = self._pitch_blend(pitch)
        lo = self.layers[i].x0_slope(wind)
        return lo if f == 0.0 else (1.0 - f) * lo + f * self.layers[j].x0_slope(wind)


class _Layer:
    """One pitch set-point's table over wind (the original one-dimensional schedule)."""

    def __init__(self, pts):
        self.wind = np.array([t[0] for t in pts])
        self.K = np.stack([t[1] for t in pts])
        self.KP = np.stack([t[2] for t in pts])
        self.KI = np.stack([t[3] for t in pts])
        self.X0 = np.stack([t[4] for t in pts])
        self.KA = np.stack([t[6] for t in pts])
        self.KV = np.stack([t[7] for t in pts])

    def _bracket(self, wind: float):
        """(i, j, f): the points around a wind and the weight of the upper one."""
        w = self.wind
        if len(w) == 1 or wind <= w[0]:
            i, f = 0, 0.0
        elif wind >= w[-1]:
            i, f = len(w) - 2, 1.0
        else:
            i = int(np.searchsorted(w, wind) - 1)
            f = (wind - w[i]) / (w[i + 1] - w[i])
        return i, min(i + 1, len(w) - 1), f

    def at(self, wind: float):
        """(K, Kp, Ki, x0) at a wind speed (m/s), linearly interpolated."""
        i, j, f = self._bracket(wind)

        def lerp(a):
            return (1.0 - f) * a[i] + f * a[j]

        return lerp(self.K), lerp(self.KP), lerp(self.KI), lerp(self.X0)

    def reference_gains(self, wind: float):
        """(KA, KV) at a wind speed (m/s), interpolated as the gains are."""
        i, j, f = self._bracket(wind)
        return ((1.0 - f) * self.KA[i] + f * self.KA[j], (1.0 - f) * self.KV[i] + f * self.KV[j])

    def x0_slope(self, wind: float) -> np.ndarray:
        """d x0 / d w (N,) at a wind speed (m/s): (X0[j] - X0[i]) / (w[j] - w[i]) for the
        points around it; zero with one point or outside the table (x0 is held there)."""
        w = self.wind
        if len(w) < 2 or wind < w[0] or wind > w[-1]:
            return np.zeros(self.X0.shape[1])
        i = int(min(max(np.searchsorted(w, wind, side="right") - 1, 0), len(w) - 2))
        return (self.X0[i + 1] - self.X0[i]) / (w[i + 1] - w[i])


def _reference_gains(params, point: int) -> tuple[np.ndarray, np.ndarray]:
    """Point ``point``'s (KA, KV) (3, 3) from its parameters (zero where absent)."""
    out = []
    for names in reference_names(point).values():
        try:
            out.append(np.array([float(params[n]) for n in names]).reshape(N_WINCH, N_OUT))
        except KeyError:  # a schedule written before the reference feed-forward
            out.append(np.zeros((N_WINCH, N_OUT)))
    return out[0], out[1]
