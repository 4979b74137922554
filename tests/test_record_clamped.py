"""The rollout's record of its torques (:meth:`jumpcli.run.track._Recorder.record_torques`, compiled:
:func:`jumpcli.control.kernels.record_clamped`): the torques clipped as np.clip clips them, the clipped joints
counted, a non-finite torque the simulator's error."""

from __future__ import annotations

import numpy as np
import pytest

from jumpcli.errors import SimulationError
from jumpcli.run.track import _Recorder
from jumpcli.sim.simulation import Simulation


def test_the_recorded_torques_are_np_clips() -> None:
    sim = Simulation()
    lim = sim.torque_limit_nm
    rec = _Recorder(300, sim.model.nq, sim.model.nv)
    rng = np.random.default_rng(5)
    for i in range(300):
        tau = rng.normal(size=12) * lim * rng.choice([0.1, 1.0, 3.0])
        tau[rng.random(12) < 0.1] = lim[0]                       # at the limit exactly: not clipped
        push = rng.normal(size=3)
        applied = rec.record_torques(sim, i, tau, push)
        expected = np.clip(tau, -lim, lim)
        np.testing.assert_array_equal(applied, expected)
        np.testing.assert_array_equal(rec.a["tau_applied_nm"][i], expected)
        np.testing.assert_array_equal(rec.a["tau_cmd_nm"][i], tau)
        np.testing.assert_array_equal(rec.a["push_force_n"][i], push)
        assert rec.a["saturated_joints"][i] == np.count_nonzero(expected != tau) == sim.clamp_torques(tau)[1]
    bad = np.zeros(12)
    bad[4] = np.nan
    with pytest.raises(SimulationError, match="non-finite joint torque"):
        rec.record_torques(sim, 0, bad, np.zeros(3))
