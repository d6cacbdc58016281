"""A value scheduled on the firmware's mean wind over the high-wind band: one value up to
a wind, another from a higher one, linear between. The pitch ceiling
(``ENV_PITCH_MAX`` -> ``ENV_PITCH_HW`` over ``ENV_HW_FROM``-``ENV_HW_FULL``,
``firmware/flight_controller.py``) and the governor's floor share (``TG_FRAC`` ->
``TG_FRAC_HW``, ``firmware/tension_governor.py``) are both this. Pure arithmetic."""

from __future__ import annotations


def high_wind_blend(low: float, high: float, wind: float | None, wind_from: float,
                    wind_full: float) -> float:  # fmt: skip
    """``low`` up to ``wind_from`` (and without a wind reading, None), ``high`` from
    ``wind_full`` on, linear between (``wind_full <= wind_from``: a step at ``wind_full``).

    Examples
    --------
    >>> high_wind_blend(15.0, 5.0, 12.0, 6.0, 18.0)
    10.0
    """
    if wind is None or wind <= wind_from and wind < wind_full:
        return low
    if wind >= wind_full:
        return high
    return low + (high - low) * (wind - wind_from) / (wind_full - wind_from)


__all__ = ["high_wind_blend"]
