"""When verification may excuse a used sample that no log holds: only one sent as its process was killed.

The case comes from a CI run: agent 2 (200 Hz) was SIGKILLed right after publishing seq 511; agent 1
got it, the recorder and agent 3 did not, and agent 2's own file lost its last chunk (ticks up to
475 on record). Agent 1 then held seq 511 for the rest of the run.
"""

import numpy as np

from agents.verify import died_unrecorded


def _log(ticks, recovered=True):
    return {"tick": np.asarray(ticks, int), "recovered": recovered}


def test_the_last_sample_of_a_killed_process_is_excused():
    own, wire, lost = _log(range(476)), list(range(511)), [2.568]
    assert died_unrecorded(own, wire, lost, 511, 2.555)
    assert died_unrecorded(own, wire, lost, 512, 2.560)  # two sends in the death window


def test_a_sample_inside_a_living_process_is_not_excused():
    own, lost = _log(range(476)), [2.568]
    wire = [q for q in range(511) if q != 300]
    assert not died_unrecorded(own, wire, lost, 300, 1.5)  # later samples are on the wire: it lived on
    assert not died_unrecorded(_log(range(476), recovered=False), list(range(511)), lost, 511, 2.555)
    assert not died_unrecorded(own, list(range(511)), [], 511, 2.555)  # its liveliness never went
    assert not died_unrecorded(own, list(range(511)), [2.5], 511, 2.555)  # sent after it was lost


def test_a_restart_bounds_the_death_window():
    # process 1 up to tick 511 (own file to 475), process 2 from tick 700 on
    own = _log([*range(476), *range(700, 800)])
    wire = [*range(511), *range(700, 800)]
    lost = [2.568, 9.0]  # lost at the kill, and again at the end
    assert died_unrecorded(own, wire, lost, 511, 2.555)
    assert not died_unrecorded(own, wire, lost, 750, 3.75)  # the restarted process is alive
    assert not died_unrecorded(own, [*range(511), 600, *range(700, 800)], lost, 511, 2.555)  # 600 on record
