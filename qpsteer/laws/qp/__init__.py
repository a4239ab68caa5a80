r"""SR steering as a per-step QP with box gimbal-rate limits: :class:`QPSteering` (``"qp-sr"``, ...).

Each step poses the SR inverse with the null-motion preference as the box QP of
:func:`qpsteer.qp.sr_qp` (the formulation and its accuracy are explained in :mod:`qpsteer.qp.problem`)
over the box of :mod:`qpsteer.qp.limits`, and:

1. **Box inactive.** With :math:`W = I` the QP's unconstrained optimum is the closed-form SR (+ null)
   law with :math:`k + \varepsilon` (:data:`~qpsteer.qp.K_FLOOR`). When those rates lie in the box
   they are the QP's optimum (the KKT conditions with no active bound are exactly the closed form),
   so they are returned without calling the solver: ``Step.status`` is :data:`BOX_INACTIVE`.
2. **Guards.** A request below :data:`HDOT_ZERO` (1e-100 N m) is zero; the request is divided by a
   power of two near its size (exact), so 1e300 N m never overflows. The QP is normalised
   (:func:`qpsteer.qp.scaling.scale_qp`: rates by the box, the objective by its largest
   coefficient) before any backend sees it; a box that is a single point has one answer
   (:data:`ZERO_WIDTH_BOX`, no solver call), and a QP that is nearly a linear program (a request
   some 1e8 times what the box can deliver) is solved by the exact active-set method
   (:data:`LINEAR_LIMIT`), where the backends lose precision.
3. **Box active.** The backend (:mod:`qpsteer.qp.backends`) solves the normalised QP, bounded by
   the law's ``step_budget``. Its answer must be a finite real vector of the right length (an
   (n, 1) array is reshaped; complex, object or other shapes are a failure); it is clipped onto the
   box and verified: the exact backends' answers by the KKT check (:func:`qpsteer.qp.verify.kkt_ok`,
   refined by :func:`~qpsteer.qp.refine_active_set` if it fails), the iterative ones' always
   refined (the solver supplies the active set, the refinement makes it exact and verifies it).
4. **Cold retry.** If a warm-started call fails (iteration or time limit, an error), the backend's
   memory is dropped and, if that call took less than half the ``step_budget``, the QP is solved
   once more from a cold start: a warm start that hurts does not decide the answer. A step's
   solver time is so at most about 1.5 budgets.
5. **Fallback.** If the backend still fails, raises, or its answer fails verification, the law uses
   the closed-form SR solution (with :math:`k`) plus the null preference, scaled uniformly into the
   box (direction-preserving when 0 is inside it, clipped otherwise), and sets ``Step.fallback``.

The rates are always finite and inside the box, and ``Step.torque_error`` is ``hdot - J theta_dot``
for any finite request (computed from the unscaled rates, which are bounded by the box).

**Threads and copies.** One instance may be called from several threads: each step holds the
instance's mutex (the persistent workspace, the previous rates and the per-step scratch are instance
state), so the calls are serialised and give the rates a single-threaded caller would get. For
parallel speed use one instance per thread (or per control loop); instances share no state. With
a time limit (``step_budget``), a step whose solve runs out of time because other threads hold the
CPU falls back (flagged), so under heavy load the rates can depend on timing; with
``step_budget=None`` they do not (iteration limits only). A law pickles and
deep-copies (for a process pool or a Dask worker): the copy rebuilds its solver workspace on its
first step.

The package: :mod:`~qpsteer.laws.qp.law` (the law, its box and one step),
:mod:`~qpsteer.laws.qp.solve` (the backend call, its checks and the step budget),
:mod:`~qpsteer.laws.qp.free` (the free gimbals of ``locked=``), :mod:`~qpsteer.laws.qp.batch`
(``rates_batch``: N steps at once, from the values the law passes in),
:mod:`~qpsteer.laws.qp.factories` (the registered ``"qp-sr"``, ``"qp-sr+null"`` and ``"qp-sr+lg"``).
"""

from __future__ import annotations

from qpsteer.laws.qp.factories import make_qp_sr, make_qp_sr_lg, make_qp_sr_null
from qpsteer.laws.qp.law import BOX_INACTIVE, LINEAR_LIMIT, ZERO_WIDTH_BOX, QPSteering
from qpsteer.laws.qp.solve import DEFAULT_STEP_BUDGET, FLIGHT_STEP_BUDGET, STEP_BUDGET_ENV

__all__ = [
    "BOX_INACTIVE",
    "DEFAULT_STEP_BUDGET",
    "FLIGHT_STEP_BUDGET",
    "LINEAR_LIMIT",
    "STEP_BUDGET_ENV",
    "ZERO_WIDTH_BOX",
    "QPSteering",
    "make_qp_sr",
    "make_qp_sr_lg",
    "make_qp_sr_null",
]
