"""One compiled kernel serves every way a scenario reaches the simulator.

numba compiles the kernel once per signature, and it types a read-only array apart from a
writable one: a validated scenario's arrays are read-only, an unpickled or deep-copied one's
are writable. Each further signature costs a fresh install (and each process of a test run) a
compilation of some 20 s, so the simulator hands the kernel read-only arrays whatever it got.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np

from savmarl.scenario import get_builtin
from savmarl.sim import Simulator
from savmarl.sim.kernel import advance_step


def _step(sim: Simulator) -> None:
    sim.step(np.arange(sim.n_zones))


def test_unpickled_and_copied_simulations_reuse_the_compiled_kernel():
    scenario = get_builtin("atlanta21")
    sim = Simulator(scenario)
    sim.reset(seed=0)
    _step(sim)
    compiled = set(advance_step.signatures)
    # a scenario sent to a worker process, a pickled env's simulator, a deep copy
    unpickled = Simulator(pickle.loads(pickle.dumps(scenario)))
    unpickled.reset(seed=0)
    for other in (unpickled, pickle.loads(pickle.dumps(sim)), copy.deepcopy(sim)):
        _step(other)
    assert set(advance_step.signatures) == compiled
