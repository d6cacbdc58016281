"""The default DBC is parsed and compiled once a process on each side (the firmware's
``CanCodec``, the plant's ``PlantCodec``): a later codec shares the frozen message
codecs, keeps its own tables, and a DBC named by path is compiled afresh."""

from firmware.can.database import CanCodec, default_dbc_path
from plant_sim.can_link import DEFAULT_DBC, PlantCodec


def test_firmware_codecs_share_the_default_compile():
    a, b = CanCodec(), CanCodec()
    assert a.db is b.db and a.compiled is not b.compiled
    assert all(a.compiled[n] is b.compiled[n] for n in a.compiled)
    b.compiled.pop("Plant_Sync")  # a codec's table is its own
    assert "Plant_Sync" in a.compiled and "Plant_Sync" in CanCodec().compiled
    own = CanCodec(default_dbc_path())
    assert own.db is not a.db and own.compiled["Plant_Sync"] is not a.compiled["Plant_Sync"]
    assert own.compiled["Plant_Sync"].unpack(bytes(8)) == a.compiled["Plant_Sync"].unpack(bytes(8))


def test_plant_codecs_share_the_default_compile():
    a, b = PlantCodec(), PlantCodec(str(DEFAULT_DBC))
    assert a.db is b.db and a.compiled is not b.compiled
    assert all(a.compiled[n] is b.compiled[n] for n in a.compiled)
    assert a.sync_codec is b.sync_codec and a.unknown == b.unknown == 0
