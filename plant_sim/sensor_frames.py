"""A period's sensor readings and its frames' payloads in one compiled call.

The plant's lean period (``HilPlant.frames`` without a fault injector) reads the sensors
(:func:`plant_sim.sensors.sensor_values`) into the period's values and packs every frame
of the period from them (:func:`plant_sim.can_link.pack_fields`). In a period without the
anemometer's frame nothing happens between the two (its speed and direction are Python's
``math.hypot`` and ``atan2``, taken in the periods that send it), so
:func:`sensor_payloads` makes them one call: the same two kernels, in the same order, on
the same arrays. The two calls stay the reference: the periods with the anemometer take
them, and ``tests/plant/test_lean_period_frames_match_the_general_path.py`` checks both
against the frame-by-frame path.
"""

from __future__ import annotations

from .can_link import pack_fields
from .jit import jit
from .sensors import sensor_values


@jit
def sensor_payloads(x, ucmd, wind, prm, n, bias, slip, lu_zero, rev_per_metre, loads, tension,
                    length, values, fields, limits, lengths, buf):  # fmt: skip
    """:func:`sensor_values` into ``values`` (its ``out``: the period's values, the reading
    first), then :func:`pack_fields` of ``values`` into ``buf``; returns pack_fields'
    answer (the first NaN signal, or -1)."""
    sensor_values(x, ucmd, wind, prm, n, bias, slip, lu_zero, rev_per_metre, loads, tension,
                  length, values)  # fmt: skip
    return pack_fields(values, fields, limits, lengths, buf)


__all__ = ["sensor_payloads"]
