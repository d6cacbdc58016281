"""The plant's compiled frame packer (``PlantCodec.group_packer``: one numba call,
``plant_sim.can_link.pack_fields``, over the DBC's ``field_layout``) against cantools, for
every message of the DBC and every signal over its whole range: the frames' ids and
lengths, and payloads byte for byte cantools' encoding of each value saturated at its
range (values inside, at both ends, half way between two codes, beyond the ends); a NaN
refused, naming its signal, as the codec's ``pack_saturated`` refuses it."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from firmware.can.codegen import field_layout
from plant_sim.can_link import PlantCanError, PlantCodec
from tools.rig.inproc_bus import Frame

CODEC = PlantCodec(frame_type=Frame)
MESSAGES = sorted(CODEC.db.messages, key=lambda m: m.frame_id)


def _value(sig, rng: random.Random) -> float:
    """A value of one signal: inside, at an end, exactly between two codes (round half to
    even decides), or beyond an end."""
    lo, hi = sig.minimum, sig.maximum
    span = hi - lo
    pick = rng.randrange(6)
    if pick == 0:
        return rng.choice([lo, hi])
    if pick == 1 and not sig.conversion.is_float:
        code = rng.randrange(0, max(1, int(span / sig.scale)))
        return lo + (code + 0.5) * sig.scale
    if pick == 2:
        return rng.choice([lo - rng.uniform(0, span) - 1.0, hi + rng.uniform(0, span) + 1.0])
    v = rng.uniform(lo, hi)
    return v if sig.conversion.is_float or sig.scale != 1 else float(round(v))


def _cantools(msg, values):
    """cantools' payload of ``values`` (signal order) saturated at each signal's range."""
    signals = zip(msg.signals, values, strict=True)
    clipped = {s.name: min(max(v, s.minimum), s.maximum) for s, v in signals}
    return msg.encode(clipped, scaling=True, strict=False)


def _group_packer(codecs):
    """The kernel packer of ``codecs`` in order, each taking the next of its signals' values
    from one flat array; (packer, each message's indices into that array)."""
    picks, n = [], 0
    for mc in codecs:
        picks.append(list(range(n, n + len(mc.signals))))
        n += len(mc.signals)
    return CODEC.group_packer(codecs, picks), picks


@pytest.mark.parametrize("seed", range(4))
def test_every_message_packed_by_the_kernel_is_cantools_encoding(seed):
    rng = random.Random(seed)
    msgs = MESSAGES[:]
    rng.shuffle(msgs)
    codecs = [CODEC.compiled[m.name] for m in msgs]
    pack, picks = _group_packer(codecs)
    for _ in range(400):
        values = np.array([_value(s, rng) for m in msgs for s in m.signals])
        frames = pack(values)
        assert [(f.arbitration_id, f.is_extended_id, f.dlc) for f in frames] == [
            (m.frame_id, m.is_extended_frame, m.length) for m in msgs
        ]
        for m, f, pick in zip(msgs, frames, picks, strict=True):
            want = _cantools(m, values[pick].tolist())
            assert bytes(f.data) == want, (m.name, values[pick], bytes(f.data).hex(), want.hex())
            # the codec's own saturating pack (tested against cantools) agrees
            assert bytes(f.data) == CODEC.compiled[m.name].pack_saturated(*values[pick].tolist())


def test_the_kernel_refuses_a_nan_naming_its_signal():
    codecs = [CODEC.compiled[n] for n in ("IMU_Attitude", "GNSS_Altitude", "Plant_Sync")]
    picks = [[0, 1, 2], [3, 4], [5, 6]]
    pack = CODEC.group_packer(codecs, picks)
    values = np.zeros(7)
    values[4] = math.nan
    with pytest.raises(PlantCanError, match=r"GNSS_Altitude\.Vertical_Speed: NaN"):
        pack(values)
    with pytest.raises(ValueError, match=r"GNSS_Altitude\.Vertical_Speed: NaN"):
        codecs[1].pack_saturated(0.0, math.nan)


def test_the_layout_names_every_signal_of_every_frame():
    codecs = [CODEC.compiled[m.name] for m in MESSAGES]
    picks = [list(range(len(mc.signals))) for mc in codecs]
    layout = field_layout(codecs, picks)
    assert layout.names == tuple(f"{mc.name}.{s}" for mc in codecs for s in mc.signals)
    assert layout.fields.shape == (len(layout.names), 5)
    assert layout.frames == tuple((mc.frame_id, mc.is_extended, mc.length) for mc in codecs)


DBC_ODD_FIELDS = """VERSION ""
BS_:
BU_: A B
BO_ 300 Odd: 8 A
 SG_ Small : 3|12@1- (0.5,-10) [-1000|1000] "" B
 SG_ Flag : 15|1@1+ (1,0) [0|1] "" B
 SG_ Wide : 16|48@1+ (1,0) [0|281474976710655] "" B
BO_ 301 Double: 8 A
 SG_ D : 0|64@1- (1,0) [-1e300|1e300] "" B
BO_ 302 ScaledFloat: 4 A
 SG_ F : 0|32@1- (0.25,3) [-1e6|1e6] "" B
SIG_VALTYPE_ 301 D : 2;
SIG_VALTYPE_ 302 F : 1;
"""


def test_fields_the_rig_dbc_lacks_pack_as_cantools():
    """Signed fields off the byte grid with a scale and offset, one bit, 48 bits, an IEEE
    float64 and a scaled float32: the kernel's other branches, against cantools."""
    import cantools

    from firmware.can.codegen import compile_database

    db = cantools.database.load_string(DBC_ODD_FIELDS, database_format="dbc")
    compiled = compile_database(db)
    msgs = list(db.messages)
    codecs = [compiled.by_name[m.name] for m in msgs]
    pack, picks = _group_packer(codecs)
    rng = random.Random(7)
    for _ in range(2000):
        values = np.array([_value(s, rng) for m in msgs for s in m.signals])
        for m, f, pick in zip(msgs, pack(values), picks, strict=True):
            assert bytes(f.data) == _cantools(m, values[pick].tolist()), (m.name, values[pick])
