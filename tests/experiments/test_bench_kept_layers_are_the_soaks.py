"""The turbulence envelope's kept configuration, which ``lta bench loop`` times and the
fault-table tests fly: its gains and layers (``tools.experiments.turbulence.KEPT_GAINS``,
``KEPT_LAYERS``) are the ones ``make soak``
flies (the Makefile's ``SOAK_ARGS``), in the same order, and each file exists. One source,
checked: a layer added to the soak and not to the bench (or the other way) fails here."""

from __future__ import annotations

import re

from rig_files import REPO

from tools.experiments.turbulence import KEPT_GAINS, KEPT_LAYERS


def soak_params() -> list[str]:
    """The ``--params`` files of the Makefile's ``SOAK_ARGS``, in order, ``$(SOAK_LAYERS)``
    expanded."""
    text = (REPO / "Makefile").read_text()
    layers = re.search(r"^SOAK_LAYERS := (\S+)$", text, re.M).group(1)
    args = re.search(r"^SOAK_ARGS \?= ((?:.*\\\n)*.*)$", text, re.M).group(1)
    args = args.replace("\\\n", " ").replace("$(SOAK_LAYERS)", layers)
    return re.findall(r"--params (\S+)", args)


def test_bench_flies_the_soaks_layers_in_order():
    soak = soak_params()
    bench = [KEPT_GAINS, *KEPT_LAYERS]
    assert len(soak) == 7  # lqi-split and its six layers
    assert [str(p.relative_to(REPO)) for p in bench] == soak
    assert all(p.is_file() for p in bench)
