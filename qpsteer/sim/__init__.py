"""The simulator: a law flown over a torque request, sampled or continuous, one run or N in lockstep.

:mod:`~qpsteer.sim.simulator` (:func:`qpsteer.simulate`, the methods and outcomes),
:mod:`~qpsteer.sim.sampled` (zero-order hold), :mod:`~qpsteer.sim.continuous` (DOP853 with the law
inside), :mod:`~qpsteer.sim.request` (the torque request and its breaks), :mod:`~qpsteer.sim.trajectory`
(the record of a run), :mod:`~qpsteer.sim.batch` (:func:`qpsteer.simulate_batch`),
:mod:`~qpsteer.sim.batch_requests` (N runs' requests), :mod:`~qpsteer.sim.batch_metrics` and
:mod:`~qpsteer.sim.trajectory_batch` (N runs' metrics and record).
"""
