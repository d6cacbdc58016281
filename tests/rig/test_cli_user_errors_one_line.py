"""User errors reach the operator as one line on stderr with exit status 2, no traceback."""

import subprocess
import sys
from pathlib import Path

import pytest
from rig_files import REPO

LTA = [sys.executable, "-m", "tools.cli"]


def run(*args, cwd=None):
    return subprocess.run([*LTA, *args], capture_output=True, text=True, cwd=cwd, timeout=120)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["trim", "--wind", "abc"], "--wind: expected a number, got 'abc'"),
        (["trim", "--altitude", "-5"], "--altitude: expected a number > 0"),
        (["trim", "--pitch", "60"], "unreachable"),
        (["trim", "--wind", "45"], "outside what the vehicle can hold"),
    ],
)
def test_bad_trim_input_is_one_line_exit_2(args, needle):
    r = run(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert needle in lines[0]
    assert "Traceback" not in r.stderr


def test_vehicle_file_that_is_not_toml(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("this is = = not toml\n")
    r = run("trim", "--vehicle", str(bad))
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1
    assert str(bad) in r.stderr and "TOML" in r.stderr


def test_scenario_with_unknown_key_fails_before_starting(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text("[run]\nduration = 10\nspeed = 3\n")
    r = run("hil", "--scenario", str(sc), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert "unknown key 'speed'" in r.stderr
    assert not (tmp_path / "out").exists()  # nothing was started, nothing written


# ---------------------------------------------------------------- bad files, every subcommand
PAPER = str(REPO / "plant_sim" / "scenarios" / "paper.toml")


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    """A rig.parm without a gain schedule, a .parm with an unknown name, a TOML that is not
    TOML, a CAN trace that does not exist."""
    d = tmp_path_factory.mktemp("bad-files")
    rig = d / "rig.parm"
    rig.write_text("WNCH_DRUM_R 0.15\nWNCH_GEAR 10\nWNCH_LEN0_1 150\nWNCH_LEN0_2 150\n"
                   "WNCH_LEN0_3 150\n")  # fmt: skip
    junk = d / "junk.parm"
    junk.write_text("NOT_A_PARAM 1\n")
    gains = d / "gains.parm"
    gains.write_text("SCH_COUNT 1\nSCH0_WIND 8\n")  # a schedule cut short
    toml = d / "bad.toml"
    toml.write_text("this is = = not toml\n")
    return {"rig": rig, "junk": junk, "gains": gains, "toml": toml, "dir": d}


BAD_RUNS = [
    # (subcommand and arguments with {placeholders}, text the one line must hold)
    (["sim", "--scenario", PAPER, "--params", "{rig}", "--duration", "1"], "no gain schedule"),
    (["sim", "--scenario", PAPER, "--params", "{junk}"], "unknown parameter 'NOT_A_PARAM'"),
    (["sim", "--scenario", PAPER, "--params", "{dir}/none.parm"], "cannot read parameter file"),
    (["sim", "--scenario", "{toml}"], "TOML"),
    (["sim", "--params", "{rig}"], "--params: only with --scenario"),
    (["sim"], "give --open-loop or --scenario"),
    (["sim", "--open-loop", "--vehicle", "{toml}"], "TOML"),
    (["hil", "--scenario", PAPER, "--params", "{rig}", "--out", "{dir}/hil"], "no gain schedule"),
    (
        ["hil", "--scenario", PAPER, "--params", "{gains}", "--out", "{dir}/hil"],
        "gain schedule point 0 of SCH_COUNT 1 incomplete",
    ),
    (
        ["hil", "--scenario", PAPER, "--restart-firmware-at", "1e9", "--out", "{dir}/hil"],
        "--restart-firmware-at",
    ),
    (["hil", "--scenario", "{toml}", "--out", "{dir}/hil"], "TOML"),
    (["replay", "--trace", "{dir}/none.log", "--params", "{rig}"], "no gain schedule"),
    (
        ["replay", "--trace", "{dir}/none.log", "--params", "{rig}", "--params", "{gains}"],
        "incomplete",
    ),
    (["replay", "--trace", "{dir}/none.log", "--params", "{junk}"], "unknown parameter"),
    (["trim", "--vehicle", "{toml}"], "TOML"),
    (["force-ratio", "--vehicle", "{toml}"], "TOML"),
    (["design", "--vehicle", "{toml}", "--out", "{dir}/design"], "TOML"),
    (["paper", "--vehicle", "{toml}", "--out", "{dir}/paper"], "TOML"),
    (["bus-load", "--dbc", "{toml}"], "{toml}"),
    (["campaign", "{toml}", "--out", "{dir}/camp"], "TOML"),
    (["campaign", "{dir}/none.toml", "--out", "{dir}/camp"], "none.toml"),
    (["faults", "--gains", "{junk}", "--out", "{dir}/faults"], "unknown parameter"),
    (["faults", "--params", "{junk}", "--out", "{dir}/faults"], "unknown parameter"),
    (["soak", "--gains", "{junk}", "--out", "{dir}/soak", "--hours", "0.001"], "unknown parameter"),
    (
        ["soak", "--params", "{junk}", "--out", "{dir}/soak", "--hours", "0.001"],
        "unknown parameter",
    ),
    (
        ["turbulence", "--params", "{junk}", "--out", "{dir}/turb", "--minutes", "0.1"],
        "unknown parameter",
    ),
    (
        ["turbulence", "--gains", "{junk}", "--out", "{dir}/turb", "--minutes", "0.1"],
        "unknown parameter",
    ),
    (
        ["compare-designs", "--params", "{junk}", "--out", "{dir}/cmp", "--turb-minutes", "0"],
        "unknown parameter",
    ),
    (["demo", "--scenario", "{toml}", "--out", "{dir}/demo"], "TOML"),
    (["gs", "run", "{toml}", "--connect", "udpin:127.0.0.1:1"], "TOML"),
    (["bench", "nothing"], "nothing"),
    (["bench", "loop", "--repeats", "0"], "--repeats: expected a whole number >= 1, got '0'"),
    (["campaign", "{dir}/none.toml", "--seed", "-1"], "--seed: expected a whole number >= 0"),
]


@pytest.mark.parametrize("args, needle", BAD_RUNS, ids=[" ".join(a[:2]) for a, _ in BAD_RUNS])
def test_every_subcommand_bad_file_one_line_exit_2(bad_files, args, needle):
    fill = {k: str(v) for k, v in bad_files.items()}
    argv = [a.format(**fill) for a in args]
    r = run(*argv)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, (argv, r.returncode, r.stderr)
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert needle.format(**fill) in lines[0], lines[0]
    if "--out" in argv:  # refused before anything started: no rig files written
        assert not (Path(argv[argv.index("--out") + 1]) / "rig.parm").exists()
