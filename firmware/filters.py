"""The estimator's two filters, each written once (``firmware/estimator.py`` uses each twice).

:class:`ComplementaryFilter`
    An absolute, noisy measurement blended with the integral of a smooth, drifting rate:
    ``value <- value + dt (rate + (measured - value) / tc)`` (the altitude from the
    altimeter and the vertical speed; the horizontal position from GNSS position and
    velocity).
:class:`KinematicReference`
    A slow reference of a measured quantity, propagated by its kinematics and pulled toward
    the measurement with a long time constant; its innovation (measurement minus
    reference) is what the failsafes check the sensor against (the attitude by the gyros,
    the altitude by the vertical speed).

Pure arithmetic on floats or numpy arrays (arrays are updated in place): no parameters, no
clock; the estimator passes the time step, the gains and what is fresh.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def _copy(value):
    return value.copy() if isinstance(value, np.ndarray) else value


class ComplementaryFilter:
    """``value <- value + dt (rate + (measured - value) / tc)``.

    Attributes
    ----------
    value : float, numpy.ndarray or None
        The estimate; None until :meth:`start` (never started on a made-up value).
    """

    def __init__(self):
        self.value = None

    def start(self, measured) -> None:
        """Start on a measurement (a copy of it)."""
        self.value = _copy(measured)

    def correct(self, dt: float, rate, measured, tc: float) -> None:
        """One step with a fresh measurement: time constant ``tc`` (s)."""
        self.value += dt * (rate + (measured - self.value) / tc)

    def coast(self, dt: float, rate) -> None:
        """One step on the rate alone (the measurement is stale)."""
        self.value += dt * rate


class KinematicReference:
    """A kinematic reference and its innovation.

    Parameters
    ----------
    propagate : callable
        ``propagate(value, dt, rate) -> value``: the reference one step on by its rate (may
        update an array in place and return it).
    innovation : callable
        ``innovation(measured, value) -> (size, difference)``: the innovation's size (a
        float, what the failsafes compare) and the difference the correction pulls by.
    correct : callable, optional
        ``correct(value, measured, gain, hold) -> size``: the innovation and (unless
        ``hold``) the correction ``value += difference * gain`` done in place in one call,
        the same arithmetic as ``innovation`` and the update's own correction (a faster
        path for an array reference).

    Attributes
    ----------
    value : float, numpy.ndarray or None
        The reference; None until the first fresh measurement.
    innov : float
        The last innovation's size (0 at a start).
    lost : bool
        The inputs went missing since the reference was started: it starts again from the
        measurement as soon as :meth:`update` is told it may.
    """

    def __init__(
        self,
        propagate: Callable[[object, float, object], object],
        innovation: Callable[[object, object], tuple[float, object]],
        correct: Callable[[object, object, float, bool], float] | None = None,
    ):
        self._propagate = propagate
        self._innovation = innovation
        self._correct = correct
        self.value = None
        self.innov = 0.0
        self.lost = False

    def update(
        self,
        dt: float,
        rate,
        measured,
        *,
        fresh: bool,
        inputs_ok: bool,
        restart_ok: bool,
        gain: float,
        hold: bool,
    ) -> None:
        """One step.

        Parameters
        ----------
        dt : float
            Time step, s.
        rate : float or numpy.ndarray
            What the reference is propagated by (passed to ``propagate``).
        measured : float or numpy.ndarray
            The measurement (read only when ``fresh``).
        fresh : bool
            The measurement is fresh.
        inputs_ok : bool
            The reference can be trusted this step (otherwise it is lost, and restarts).
        restart_ok : bool
            A lost reference may start again from the measurement now.
        gain : float
            The correction's gain this step, ``min(1, dt / tc)``.
        hold : bool
            Propagate and measure the innovation, but do not correct (the fallback flies
            on the reference: the failed sensor must not pull it).
        """
        if not inputs_ok:
            self.lost = self.value is not None or self.lost
        if self.value is None or (self.lost and restart_ok):
            if fresh:
                self.value = _copy(measured)
                self.innov = 0.0
                self.lost = False
        else:
            self.value = self._propagate(self.value, dt, rate)
            if fresh:
                if self._correct is not None:
                    self.innov = self._correct(self.value, measured, gain, hold)
                    return
                self.innov, diff = self._innovation(measured, self.value)
                if not hold:
                    self.value += diff * gain
