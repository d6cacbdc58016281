"""The sensors' noise, drawn a block of periods at a time (``SensorSuite._draws``), is the
noise of one draw a period from the same generator (``standard_normal`` of a period's
count, times each draw's sigma), period after period across the blocks' edges."""

from __future__ import annotations

import numpy as np

from plant_sim.sensors import _DRAW_SIGMA, DRAW_BLOCK, SensorSuite


def test_block_draws_are_the_per_period_draws():
    suite = SensorSuite.__new__(SensorSuite)
    suite.noise = True
    suite.rng = np.random.default_rng([7, 0x5E50])
    suite._block, suite._block_next = None, DRAW_BLOCK
    reference = np.random.default_rng([7, 0x5E50])
    for _ in range(3 * DRAW_BLOCK + 17):
        want = reference.standard_normal(len(_DRAW_SIGMA)) * _DRAW_SIGMA
        assert suite._draws().tobytes() == want.tobytes()
