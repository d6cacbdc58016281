"""Argument types and the parser class of the ``lta`` command: one-line errors, exit 2."""

from __future__ import annotations

import argparse
import math
import sys

#: what ``--params`` means for every subcommand that flies the firmware
PARAMS_HELP = (
    ".parm file, repeatable: the files are layered in order (a later value wins, as "
    "MAVProxy's param load); the set must hold a gain schedule and the rig calibration"
)


def checked_param_files(args) -> list[str]:
    """The ``--params`` layers of a subcommand that flies the firmware over a ``--gains``
    schedule (``lta turbulence``, ``soak``, ``faults``), every file read once before anything
    starts: a bad or incomplete ``--gains`` and a bad ``--params`` file are refused here
    (``ParameterError``: one line, exit 2), not after a schedule has been designed."""
    from firmware.parameters import read_layers

    if getattr(args, "gains", None):
        read_layers([args.gains], need_rig=False)
    layers = list(args.params or [])
    if layers:
        read_layers(layers, require=False)
    return layers


class UsageError(ValueError):
    """Options that do not go together (one line on stderr, exit status 2)."""


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr and exit status 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def finite_float(text: str) -> float:
    """A finite number (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (argparse type)."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def nonnegative_int(text: str) -> int:
    """A whole number >= 0 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1 (argparse type)."""
    value = nonnegative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def nonnegative_float(text: str) -> float:
    """A finite number >= 0 (argparse type)."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value
