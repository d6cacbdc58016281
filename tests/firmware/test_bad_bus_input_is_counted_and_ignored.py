"""Bad bus input is counted and ignored, and the lockstep loop keeps its rate.

A third client on the bus (in-process: a third python-can virtual bus on the run's
channel; multi-process: a third client of the embedded hub) sends frames of unknown ids
(standard and extended, among them the extended twin of the sync frame's id), error
frames, frames of known ids with the wrong length (the sync frame among them) or as remote
requests, and a flood of junk. The firmware counts each in ``unknown_frames`` or
``bad_frames``, exactly, and so does the plant, which hears them too; every sync is
answered, one control step each, and the trajectory is the clean run's, byte for byte.

Scenario ``tests/data/short.toml`` (8 s, noise on).
"""

import random
import time

import can
import pytest
from rig_files import DATA

from firmware.can.database import BadFrame, CanCodec
from firmware.can.transport import open_bus
from firmware.parameters import read_parm
from plant_sim.scenario import load_scenario
from tools.rig.can_hub import start_hub
from tools.rig.closed_loop import run_in_process
from tools.rig.vcan_vm import run_lockstep_processes

SHORT = DATA / "short.toml"
CODEC = CanCodec()
KNOWN_STD = {m.frame_id for m in CODEC.db.messages if not m.is_extended_frame}
UNKNOWN_STD = [x for x in range(0x800) if x not in KNOWN_STD]
SYNC = CODEC.message("Plant_Sync")


def unknown_frames(rng: random.Random, n: int) -> list[can.Message]:
    """n frames whose ids the DBC does not define (standard, extended, and the extended
    twin of every id it does define, e.g. 0x00000080 beside the sync's 0x080)."""
    out = []
    twins = sorted(KNOWN_STD)
    for i in range(n):
        kind = i % 3
        if kind == 0:
            ident = rng.choice(UNKNOWN_STD)
            ext = False
        elif kind == 1:
            ident, ext = rng.randrange(0x800, 1 << 29), True
        else:
            ident, ext = twins[i % len(twins)], True
        dlc = rng.randrange(0, 9)
        out.append(
            can.Message(
                arbitration_id=ident,
                is_extended_id=ext,
                data=bytes(rng.randrange(256) for _ in range(dlc)),
            )
        )
    return out


def error_frames(n: int) -> list[can.Message]:
    return [
        can.Message(is_error_frame=True, arbitration_id=0x004, dlc=8, data=bytes(8))
        for _ in range(n)
    ]


def malformed_known(rng: random.Random) -> list[can.Message]:
    """Frames of ids the DBC defines, unusable: wrong length, or remote requests. The
    sync frame and a winch speed command are among them (neither may act)."""
    out = []
    for name, length in (
        ("Plant_Sync", 4),
        ("Plant_Sync", 0),
        ("IMU_Attitude", 8),
        ("GNSS_Altitude", 2),
        ("Winch1_Get_Encoder_Estimates", 3),
        ("Winch2_Set_Input_Vel", 7),
        ("LoadCell1", 1),
    ):
        m = CODEC.message(name)
        assert length != m.length
        out.append(
            can.Message(
                arbitration_id=m.frame_id,
                is_extended_id=False,
                data=bytes(rng.randrange(256) for _ in range(length)),
            )
        )
    for name in ("Plant_Sync", "Winch3_Set_Input_Vel"):
        m = CODEC.message(name)
        out.append(
            can.Message(
                arbitration_id=m.frame_id, is_extended_id=False, is_remote_frame=True, dlc=m.length
            )
        )
    return out


@pytest.fixture(scope="module")
def params(rig_params):
    gains, rig = rig_params(SHORT)
    return gains, rig, {**read_parm(gains), **read_parm(rig)}


@pytest.fixture(scope="module")
def clean(params, tmp_path_factory):
    out = tmp_path_factory.mktemp("clean")
    r = run_in_process(load_scenario(SHORT), params[2], out)
    assert r["firmware"]["unknown_frames"] == r["firmware"]["bad_frames"] == 0
    return (out / "truth.csv").read_bytes(), r


def run_with_junk(params, out, junk_of_period):
    sent = {"unknown": 0, "bad": 0}

    def on_period(k, bus):
        unknown, bad = junk_of_period(k)
        for m in unknown + bad:
            bus.send(m)
        sent["unknown"] += len(unknown)
        sent["bad"] += len(bad)
        while bus.recv(0) is not None:  # the third client hears everything: drop it
            pass

    r = run_in_process(load_scenario(SHORT), params[2], out, on_period=on_period)
    return r, sent


def assert_loop_kept_its_rate(r, sc):
    fw, pl = r["firmware"], r["plant"]
    assert pl["periods"] == sc.n_periods  # run_in_process raises on a sync left unanswered
    assert fw["scheduler"]["ticks"] == sc.n_periods  # one control step per sync, no more
    assert fw["sync_gaps"] == 0 and fw["sync_repeats"] == 0
    assert fw["scheduler"]["tasks"]["control"]["runs"] == sc.n_periods


def test_junk_without_valid_ids_is_counted_and_changes_nothing(params, clean, tmp_path):
    """Unknown ids and error frames every period, and a flood of 500 junk frames in each
    of ten periods across the set-point step (t = 1.95 .. 2.05 s)."""
    sc = load_scenario(SHORT)
    rng = random.Random(4)

    def junk(k):
        n = 500 if 195 <= k < 205 else 3
        return unknown_frames(rng, n), error_frames(1 if k % 4 == 0 else 0)

    r, sent = run_with_junk(params, tmp_path, junk)
    fw, pl = r["firmware"], r["plant"]
    assert sent["unknown"] == 3 * (sc.n_periods - 10) + 500 * 10
    assert fw["unknown_frames"] == sent["unknown"]
    assert fw["bad_frames"] == sent["bad"] == sc.n_periods // 4
    assert pl["unknown_frames"] == sent["unknown"]  # the plant heard them too, and counted
    assert pl["bad_frames"] == sent["bad"]
    assert_loop_kept_its_rate(r, sc)
    assert (tmp_path / "truth.csv").read_bytes() == clean[0]


def test_known_ids_with_wrong_length_or_rtr_are_bad_and_ignored(params, clean, tmp_path):
    """A short sync frame does not step the loop, a 7-byte speed command is not applied,
    an 8-byte attitude frame does not reach the estimator: all counted, the trajectory
    unchanged."""
    sc = load_scenario(SHORT)
    rng = random.Random(5)
    r, sent = run_with_junk(params, tmp_path, lambda k: ([], malformed_known(rng)))
    fw, pl = r["firmware"], r["plant"]
    assert sent["bad"] == 9 * sc.n_periods
    assert fw["bad_frames"] == sent["bad"]
    assert fw["unknown_frames"] == 0
    assert pl["bad_frames"] == sent["bad"]
    assert_loop_kept_its_rate(r, sc)
    assert (tmp_path / "truth.csv").read_bytes() == clean[0]


def test_flood_over_the_hub_between_two_processes(params, clean, tmp_path):
    """The firmware and the plant as processes on the hub, a third client flooding 6000
    junk frames (unknown ids, error frames, malformed known ids) once the run is under
    way: counted exactly, every sync answered, the clean run's trajectory."""
    sc = load_scenario(SHORT)
    rng = random.Random(6)
    batch = []
    for _ in range(600):
        batch += unknown_frames(rng, 8) + error_frames(1) + malformed_known(rng)[:1]
    # The flood's last frame: an id unknown_frames never draws (its extended ids below 0x800
    # are the known ids' twins only), so a listener can tell when the hub relayed it all.
    sentinel = can.Message(arbitration_id=UNKNOWN_STD[-1], is_extended_id=True, data=b"end")
    batch.append(sentinel)
    n_unknown = 600 * 8 + 1
    n_bad = 600 * 2
    report = {}
    with start_hub() as hub:
        junk = open_bus(hub.spec)
        watch = open_bus(hub.spec)  # hears the flood as the firmware and the plant do

        def sync_counter(m):
            if m is None or m.arbitration_id != SYNC.frame_id or m.is_extended_id:
                return None
            try:  # the flood's malformed frames include a short Plant_Sync
                return CODEC.decode(m)[1]["Frame_Counter"]
            except BadFrame:
                return None

        def during(fw, plant):
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:  # wait for sync 100 (1 s in)
                k = sync_counter(junk.recv(1.0))
                if k is not None and k >= 100:
                    break
            t0 = time.monotonic()
            for m in batch:
                junk.send(m)
            report["flood_s"] = time.monotonic() - t0
            # The hub relays to every client in the order it reads, so once the listener
            # has the sentinel the firmware and the plant have the whole flood queued ahead
            # of the next sync. The firmware answers sync K + 1 (K the last one before the
            # sentinel) only after reading what came before it, and the plant sends K + 2
            # only after reading that answer: both have then counted the whole flood.
            last, delivered_at = None, None
            while time.monotonic() < deadline and plant.poll() is None:
                m = watch.recv(0.5)
                k = sync_counter(m)
                if k is not None:
                    last = k
                    if delivered_at is not None and k >= delivered_at + 2:
                        break
                elif (
                    m is not None
                    and m.is_extended_id
                    and m.arbitration_id == sentinel.arbitration_id
                ):
                    delivered_at = last
            report["flood_counted_in_run"] = delivered_at is not None and plant.poll() is None
            report["plant_still_running"] = plant.poll() is None
            junk.shutdown()
            watch.shutdown()

        r = run_lockstep_processes(SHORT, hub.spec, tmp_path, list(params[:2]), during=during)
    fw, pl = r["firmware"], r["plant"]
    print(
        f"\nflood of {len(batch)} frames sent in {report['flood_s']:.2f} s; "
        f"plant resends {pl['sync_resends']}"
    )
    assert report["plant_still_running"]  # the flood landed inside the run
    assert report["flood_counted_in_run"]  # and was relayed whole before the run's end
    assert fw["unknown_frames"] == n_unknown
    assert fw["bad_frames"] == n_bad
    assert pl["unknown_frames"] == n_unknown and pl["bad_frames"] == n_bad
    assert pl["periods"] == sc.n_periods
    assert fw["scheduler"]["ticks"] == sc.n_periods
    assert fw["sync_gaps"] == 0
    assert (tmp_path / "truth.csv").read_bytes() == clean[0]


def test_on_frames_is_on_frame_one_by_one(params, tmp_path):
    """``FlightController.on_frames`` (the in-process loop's: a period's frames at once)
    leaves the firmware as ``on_frame`` of each frame in turn does: a twin controller fed
    every batch frame by frame, junk among them, ends with the same state, commands,
    counters and events."""
    from firmware.flight_controller import FlightController
    from tools.rig.closed_loop import firmware_params, mission_of
    from tools.rig.inproc_bus import Frame, InProcessBus

    sc = load_scenario(SHORT)
    rng = random.Random(1414)
    twin_bus = InProcessBus(f"on-frames-twin-{id(tmp_path)}")  # no peer: what it sends is lost
    twin = FlightController(
        firmware_params(params[2], sc.control_rate), twin_bus,
        codec=CanCodec(frame_type=Frame), mission=mission_of(sc), autostart=True,
    )  # fmt: skip
    batches = []

    def attach(fc):
        batch = fc.on_frames

        def both(frames):
            batches.append(len(frames))
            batch(frames)
            for m in frames:
                twin.on_frame(m)
            assert (twin.commands == fc.commands).all()

        fc.on_frames = both
        attach.fc = fc

    def on_period(k, bus):
        if k % 7 == 0:
            for m in unknown_frames(rng, 2) + error_frames(1) + malformed_known(rng)[:3]:
                bus.send(m)
        while bus.recv(0) is not None:
            pass

    run_in_process(sc, params[2], None, attach=attach, on_period=on_period, duration=3.0)
    fc = attach.fc
    assert max(batches) > 10  # whole periods went through on_frames
    assert (twin.est.x == fc.est.x).all() and (twin.commands == fc.commands).all()
    a, b = fc.status(), twin.status()
    for s in (a, b):
        s.pop("scheduler")
    assert a == b and a["unknown_frames"] > 0 and a["bad_frames"] > 0
    twin.close()
    twin_bus.shutdown()
