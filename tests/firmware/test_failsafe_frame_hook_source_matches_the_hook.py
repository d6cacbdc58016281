"""The failsafes' frame hook as statements (``FailsafeManager.vehicle_frame_hook_source``,
run in line by the firmware's generated frame paths) changes the manager's frame state
exactly as :meth:`FailsafeManager.on_vehicle_frame` does, for every message of the DBC:
the last vehicle frame's time, the window's count per fast frame, the anemometer's and
each load cell's last time; frames seen twice, and a window replaced between them (as
``_measure`` replaces it), included."""

from __future__ import annotations

from firmware.can.database import CanCodec
from firmware.failsafe import FailsafeManager
from firmware.parameters import ParamStore

STATE = ("last_vehicle_us", "window_ids", "wind_last_us", "lc_last_us")


def _state(fs: FailsafeManager) -> dict:
    return {k: (dict(v) if isinstance(v, dict) else list(v) if isinstance(v, list) else v)
            for k in STATE for v in [getattr(fs, k)]}  # fmt: skip


def test_hook_source_matches_on_vehicle_frame_for_every_message():
    names = [mc.name for mc in CanCodec().compiled.values()]
    assert "LoadCell2" in names and "Anemometer" in names and "IMU_Attitude" in names
    by_method = FailsafeManager(ParamStore(), rate=100.0)
    by_source = FailsafeManager(ParamStore(), rate=100.0)
    hooks = {}
    for name in names:
        body = "\n".join(f"    {line}" for line in by_source.vehicle_frame_hook_source(name, "fs"))
        scope = {"fs": by_source}
        exec(f"def hook(t):\n{body}\n", scope)  # noqa: S102
        hooks[name] = scope["hook"]
    t = 1_000
    for _ in range(3):
        for name in names:
            t += 10_000
            by_method.on_vehicle_frame(name, t)
            hooks[name](t)
            assert _state(by_source) == _state(by_method), name
        # a new window between the rounds, as the manager's _measure starts one
        by_method.window_ids, by_source.window_ids = {}, {}
    assert by_method.lc_last_us == [t - 10_000 * (len(names) - 1 - names.index(f"LoadCell{i}"))
                                    for i in (1, 2, 3)]  # fmt: skip
