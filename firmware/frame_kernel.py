"""The firmware's steady run of frames, compiled: a control period's frames decoded,
checked and stored by one call (``FlightController``'s generated run path).

A period's frames come as one run (``FlightController.on_frames``). In a steady period
every sensor frame is in its DBC range with bytes that moved, and every value is finite:
then each frame's path (``FlightController._frame_block``) takes its short branch, and most
of its handlers only store the frame's values into the estimator's arrays and note the
frame's time. :func:`steady_run` does the decoding, the checks and those stores in one
compiled call over the DBC's :func:`~firmware.can.codegen.field_layout` (the codec's own
arithmetic, ``raw * scale + offset``, operation for operation), and says whether the run
was steady; the generated path then does the rest in Python (the time records, the
failsafes' frame hook, the handlers that are not stores, the sync). A run that is not
steady changes nothing here and takes the path frame by frame, which is also the
reference this kernel is tested against
(``tests/firmware/test_steady_run_matches_the_frame_path.py``).

The algorithm is free of the flight controller: arrays in, arrays out.
"""

from __future__ import annotations

import numpy as np

from .can.codegen import FIELD_FLOAT, FIELD_FLOAT_LINEAR, FIELD_INT_LINEAR, field_layout
from .jit import jit

#: columns of :func:`steady_run`'s ``spec`` (n, 4) int64, per signal
SPEC_SIGNED, SPEC_CHECKED, SPEC_DEST, SPEC_TENSION = 0, 1, 2, 3


class SteadyRunLayout:
    """The tables :func:`steady_run` reads for a run of frames of the messages ``codecs``
    (in order): the DBC's fields of each, ``checked`` (names of the messages whose
    values must be inside their DBC range), and the stores: ``stores[name]`` per signal
    (index into the estimator's inputs or -1, factor, index into the tensions or -1).
    ``index[i]`` is the first signal of message ``i`` in the decoded values."""

    def __init__(self, codecs, checked, stores: dict):
        picks, index, k = [], [], 0
        for mc in codecs:
            index.append(k)
            picks.append(list(range(k, k + len(mc.signals))))
            k += len(mc.signals)
        layout = field_layout(codecs, picks)
        n = len(layout.names)
        self.index = tuple(index)
        self.fields = layout.fields
        self.limits = layout.limits
        self.kinds = tuple(int(kind) for kind in layout.fields[:, 4])
        spec = np.full((n, 4), -1, dtype=np.int64)
        spec[:, SPEC_SIGNED] = layout.signed
        spec[:, SPEC_CHECKED] = 0
        factor = np.ones(n)
        for i, mc in enumerate(codecs):
            first = index[i]
            if mc.name in checked:
                spec[first : first + len(mc.signals), SPEC_CHECKED] = 1
            for j, (dest, f, tension) in enumerate(stores.get(mc.name, ())):
                spec[first + j, SPEC_DEST], factor[first + j] = dest, f
                spec[first + j, SPEC_TENSION] = tension
        self.spec, self.factor = spec, factor
        offsets = [0]
        for mc in codecs:
            offsets.append(offsets[-1] + mc.length)
        self.offsets = np.array(offsets, dtype=np.int64)
        self.out = np.zeros(n)  # the decoded values of the last steady run

    def run(self, data: bytes, inputs: np.ndarray, tensions: np.ndarray) -> bool:
        """:func:`steady_run` of the joined payloads ``data`` over these tables."""
        data = np.frombuffer(data, dtype=np.uint8)
        return steady_run(data, self.offsets, self.fields, self.spec, self.limits, self.factor,
                          inputs, tensions, self.out)  # fmt: skip


@jit
def steady_run(data, offsets, fields, spec, limits, factor, inputs, tensions, out):
    """Decode, check and store a run of frames, or nothing at all.

    ``data`` the frames' payloads one after the other (frame ``s`` from ``offsets[s]`` to
    ``offsets[s + 1]``), ``fields`` and ``limits`` the run's
    :func:`~firmware.can.codegen.field_layout` (its value indices the signals' order),
    ``spec`` per signal (``SPEC_*``): two's complement, range-checked, index into
    ``inputs`` and into ``tensions`` (-1: none). Each value is decoded as the generated
    ``unpack`` decodes it (the raw code, an IEEE float32 or float64, ``raw * scale +
    offset`` for the linear kinds) into ``out``. The run is steady when every value is
    finite and every range-checked value is inside ``[lo, hi]`` (a NaN is not); only
    then is each stored value written, ``inputs[dest] = value * factor`` (a factor of 1
    gives the value itself) and ``tensions[t] = value``. Returns whether it was steady.
    """
    n_slots = offsets.shape[0] - 1
    payload = np.zeros(n_slots, dtype=np.uint64)
    for s in range(n_slots):
        p = np.uint64(0)
        for b in range(offsets[s + 1] - offsets[s]):
            p |= np.uint64(data[offsets[s] + b]) << np.uint64(8 * b)
        payload[s] = p
    f32 = np.empty(1, dtype=np.float32)
    f64 = np.empty(1, dtype=np.float64)
    f32_bits, f64_bits = f32.view(np.uint32), f64.view(np.uint64)
    steady = True
    for k in range(fields.shape[0]):
        slot, start, length, kind = fields[k, 1], fields[k, 2], fields[k, 3], fields[k, 4]
        bits = payload[slot] >> np.uint64(start)
        if length < 64:
            bits &= (np.uint64(1) << np.uint64(length)) - np.uint64(1)
        if kind == FIELD_FLOAT or kind == FIELD_FLOAT_LINEAR:
            if length == 32:
                f32_bits[0] = np.uint32(bits)
                raw = np.float64(f32[0])
            else:
                f64_bits[0] = bits
                raw = f64[0]
        else:
            sign = (bits >> np.uint64(length - 1)) & np.uint64(1)
            if spec[k, SPEC_SIGNED] and length < 64 and sign:
                code = np.int64(bits) - (np.int64(1) << np.int64(length))
            else:
                code = np.int64(bits)
            raw = np.float64(code)
        if kind == FIELD_INT_LINEAR or kind == FIELD_FLOAT_LINEAR:
            value = raw * limits[k, 3] + limits[k, 2]
        else:
            value = raw
        out[k] = value
        if not np.isfinite(value):
            steady = False
        elif spec[k, SPEC_CHECKED] and not (limits[k, 0] <= value <= limits[k, 1]):
            steady = False
    if not steady:
        return False
    for k in range(fields.shape[0]):
        dest = spec[k, SPEC_DEST]
        if dest >= 0:
            inputs[dest] = out[k] * factor[k]
        t = spec[k, SPEC_TENSION]
        if t >= 0:
            tensions[t] = out[k]
    return True


__all__ = ["SteadyRunLayout", "steady_run"]
