r"""The global IKP as an NLP: the CasADi Opti problem and the Hessian of its Lagrangian.

:func:`ikp_opti` poses what :func:`qpsteer.offline.ikp.solve_ikp` solves: the angle variables X
(n, n_var), the momentum equality at every sample, the rate bounds on the steps, and the
``"maxmin"`` or ``"barrier"`` objective. :func:`hessian_of_lagrangian` is that problem's Hessian of
the Lagrangian assembled from one sample's block (``tests/offline/test_ikp_hessian.py`` holds it to
CasADi's AD of the whole problem).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from qpsteer._validate import FloatArray

__all__ = ["RATE_MARGIN", "hessian_of_lagrangian", "ikp_opti"]

#: The rate constraint is imposed at ``(1 - RATE_MARGIN) * rate_limit``.
RATE_MARGIN = 1e-6


def ikp_opti(
    kin: Any,
    h: FloatArray,
    dt: float,
    th0: FloatArray | None,
    guess: FloatArray,
    rate_limit: float,
    rate_weight: float,
    barrier_weight: float,
    objective: str,
) -> tuple[Any, Any, Any]:
    """The IKP as a CasADi Opti problem, its angle variable X (n, n_var) and its Lagrangian's Hessian."""
    N, n = h.shape[0], kin.n
    opti = ca.Opti()
    free0 = th0 is None
    n_var = N if free0 else N - 1
    X = opti.variable(n, n_var)
    Theta = X if th0 is None else ca.horzcat(ca.DM(th0), X)
    Hv = kin.momentum.map(n_var)(X)
    opti.subject_to(ca.vec(Hv) == ca.vec(ca.DM((h if free0 else h[1:]).T)))
    step = Theta[:, 1:] - Theta[:, :-1]
    # A relative margin of RATE_MARGIN keeps IPOPT's constraint tolerance and bound relaxation
    # (about 1e-8 relative) from leaving flown rates a hair above the limit.
    lim = rate_limit * dt * (1.0 - RATE_MARGIN)
    opti.subject_to(opti.bounded(-lim, ca.vec(step), lim))
    m2v = kin.m2.map(n_var)(X)
    rate_cost = rate_weight * ca.sumsqr(step / dt) / (N - 1)
    barrier = -ca.sum2(ca.log(m2v)) / n_var
    guess_m2 = np.array([float(kin.m2(g)) for g in guess])
    s = None
    if objective == "maxmin":
        s = opti.variable()
        opti.subject_to(m2v >= s)
        if th0 is not None:
            opti.subject_to(s <= float(kin.m2(th0)))
        opti.minimize(-s + barrier_weight * barrier + rate_cost)
        opti.set_initial(s, 0.99 * float(np.min(guess_m2)))
    else:
        opti.minimize(1000.0 * barrier_weight * barrier + rate_cost)
    opti.set_initial(X, (guess if free0 else guess[1:]).T)
    hess = hessian_of_lagrangian(kin, n, n_var, dt, N, rate_weight, barrier_weight, objective, free0)
    return opti, X, hess


def hessian_of_lagrangian(
    kin: Any,
    n: int,
    n_var: int,
    dt: float,
    N: int,
    rate_weight: float,
    barrier_weight: float,
    objective: str,
    free0: bool,
) -> Any:
    """The Hessian of the IKP's Lagrangian (upper triangle) from one sample's 4 x 4 block, mapped.

    The problem :func:`solve_ikp` poses is separable by sample except for the rate cost, which is
    quadratic: the Hessian is block-diagonal (each sample's momentum, ``m^2`` and barrier terms:
    one small SX function's Hessian evaluated on every sample) plus the rate cost's constant
    band. CasADi would differentiate the whole MX graph instead (``hessian="casadi"``;
    ``benchmarks/bench_ikp.py`` compares the two). Variables and constraints are in the order
    :func:`solve_ikp` declares them: ``vec(X)`` then ``s``; the momentum rows (3 per sample), the
    rate bounds (linear, no curvature), ``s - m^2 <= 0`` per sample (``"maxmin"``),
    ``s <= m^2(theta0)``.
    """
    x = ca.SX.sym("x", n)
    lam_h, lam_m, weight = ca.SX.sym("lam_h", 3), ca.SX.sym("lam_m"), ca.SX.sym("weight")
    m2 = kin.m2(x)
    lagrangian = ca.dot(lam_h, kin.momentum(x)) - lam_m * m2 - weight * ca.log(m2)
    block = ca.Function("ikp_hess_block", [x, lam_h, lam_m, weight], [ca.hessian(lagrangian, x)[0]])
    maxmin = objective == "maxmin"
    n_x = n * n_var + (1 if maxmin else 0)
    xs, p = ca.MX.sym("x", n_x), ca.MX.sym("p", 0)
    lam_f = ca.MX.sym("lam_f")
    n_g = 3 * n_var + n * (N - 1) + ((n_var + (0 if free0 else 1)) if maxmin else 0)
    lam_g = ca.MX.sym("lam_g", n_g)
    X = ca.reshape(xs[: n * n_var], n, n_var)
    LH = ca.reshape(lam_g[: 3 * n_var], 3, n_var)
    first = 3 * n_var + n * (N - 1)
    LM = ca.reshape(lam_g[first : first + n_var], 1, n_var) if maxmin else ca.MX.zeros(1, n_var)
    scale = 1000.0 if not maxmin else 1.0  # solve_ikp's barrier objective weighs the barrier 1000x
    blocks = block.map(n_var)(X, LH, LM, lam_f * scale * barrier_weight / n_var)
    cols = np.repeat(np.arange(n * n_var), n)  # column-major: column j holds block j // n's n rows
    rows = (cols // n) * n + np.tile(np.arange(n), n * n_var)
    pattern = ca.Sparsity.triplet(n * n_var, n * n_var, rows.tolist(), cols.tolist())
    diag = ca.MX(pattern, ca.vec(blocks))
    # the rate cost rate_weight / (N - 1) * sum |Theta_{k+1} - Theta_k|^2 / dt^2: D^T D, D the differences
    # D^T D is tridiagonal: 2 on the diagonal (1 at a free end), -1 beside it; once per gimbal
    c = 2.0 * rate_weight / ((N - 1) * dt**2)
    ends = np.full(n_var, 2.0)
    ends[-1] = 1.0
    if free0:
        ends[0] = 1.0
    i = np.arange(n * n_var)
    off = np.arange(n * (n_var - 1))
    values = np.concatenate([c * np.repeat(ends, n), np.full(2 * off.size, -c)])
    band = ca.DM.triplet([*i, *off, *(off + n)], [*i, *(off + n), *off], values, n * n_var, n * n_var)
    H = diag + lam_f * band
    if maxmin:
        H = ca.diagcat(H, ca.MX(1, 1))
    return ca.Function(
        "nlp_hess_l",
        [xs, p, lam_f, lam_g],
        [ca.triu(H)],
        ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )
