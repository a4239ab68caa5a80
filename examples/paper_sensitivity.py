"""How robust are the paper's Figs. 5-7 on our runs? The tables of README "Reproducing the paper".

Prints four Markdown tables:

0. Fig. 5 (xy_axis, null law) under the conventions the missing Fig. 1 could change: the null term's
   form (lambda n or lambda n / m), the sign of the cofactor null vector (CMG numbering and gimbal
   signs only change that sign), a 45 deg azimuth of the pyramid, and the sign of the request.
1. Fig. 5 (xy_axis, null law): the run completes only while its trajectory keeps the symmetry
   theta1 = -theta4, theta2 = -theta3. Perturbations of the initial angles (theta1 alone, or a fixed
   random direction) of growing size, under both integration methods.
2. Fig. 6 (corner, null law): the height of the rate jump at the switch time under different
   integrators (it is one sample of a near-singular pseudoinverse spike).
3. Fig. 7 (corner, SR + null) with both forms of the null term, under both methods.

Run from the repository root::

    .venv/bin/python examples/paper_sensitivity.py            # all tables, a few seconds
    .venv/bin/python examples/paper_sensitivity.py --quick    # fewer rows (what the tests run)
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

import qpsteer
from qpsteer import laws
from qpsteer.laws import NondirectionalNull, PseudoInverse


class _FlippedNull(NondirectionalNull):
    """The null term with the opposite sign of the cofactor vector (another CMG numbering)."""

    def compute(self, geometry):  # type: ignore[no-untyped-def]
        rates, lam = super().compute(geometry)
        return [-r for r in rates], lam


def fig5_conventions(quick: bool = False) -> list[str]:
    """Table 0: which convention puts Fig. 5's singular state at t = 0.8 s with the run completing."""
    man = qpsteer.load_maneuver("xy_axis")
    pyr = man.array
    c = s = math.sqrt(0.5)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    az45 = qpsteer.CMGArray(pyr.gimbal_axes @ rz.T, pyr.rotor_axes @ rz.T, pyr.h0)
    lines = [
        "| null term | cofactor sign | array | request | status | t final, s | first dip of m (t < 1.2 s) "
        "| max rate, rad/s |",
        "|---|---|---|---|---|---:|---|---:|",
    ]
    for normalize in (False, True):
        for sign, null_cls in (("+", NondirectionalNull), ("-", _FlippedNull)):
            for arr_name, arr in (("pyramid", pyr), ("pyramid, azimuth 45 deg", az45)):
                for req_sign in (1.0, -1.0):
                    if quick and (sign == "-" or arr is az45 or req_sign < 0):
                        continue
                    law = PseudoInverse(null=null_cls(normalize=normalize))
                    law.name = "null"
                    traj = qpsteer.simulate(arr, law, req_sign * man.hdot(0.0), man.t_end, man.dt)
                    i = int(np.argmin(np.where(traj.t < 1.2, traj.m, np.inf)))
                    form = "lambda n / m" if normalize else "lambda n (printed)"
                    req = "+(1, 1, 0)/sqrt 2" if req_sign > 0 else "-(1, 1, 0)/sqrt 2"
                    lines.append(
                        f"| {form} | {sign} | {arr_name} | {req} | {traj.status} | {traj.t[-1]:.3f} | "
                        f"{traj.m[i]:.2g} at {traj.t[i]:.2f} s | {traj.max_rate.max():.3g} |"
                    )
    return lines


def _asymmetry(traj: qpsteer.Trajectory) -> float:
    th = traj.theta
    return float(max(np.abs(th[:, 0] + th[:, 3]).max(), np.abs(th[:, 1] + th[:, 2]).max()))


def _row(traj: qpsteer.Trajectory, *first: str) -> str:
    s = traj.summary()
    cells = [
        *first,
        s["status"],
        f"{s['t_final']:.3f}",
        f"{s['min_m']:.2g} at {s['t_min_m']:.2f} s",
        f"{s['max_rate']:.3g}",
        f"{_asymmetry(traj):.1e}",
    ]
    return "| " + " | ".join(cells) + " |"


def fig5_perturbations(quick: bool = False) -> list[str]:
    """Table 1: the Fig. 5 run under perturbed initial angles."""
    man = qpsteer.load_maneuver("xy_axis")
    sizes = [0.0, 1e-12, 1e-6, 1e-3] if quick else [0.0, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2]
    random = np.random.default_rng(1).standard_normal(4)
    lines = [
        "| perturbation, rad | direction | method | status | t final, s | min m | max rate, rad/s "
        "| max asymmetry, rad |",
        "|---|---|---|---|---:|---|---:|---:|",
    ]
    for eps in sizes:
        for kind, d in (("theta1", np.array([1.0, 0.0, 0.0, 0.0])), ("random", random)):
            if eps == 0.0 and kind == "random":
                continue
            for method in ("continuous", "sampled"):
                traj = qpsteer.simulate(man.array, laws.get("null"), man, theta0=eps * d, method=method)
                lines.append(_row(traj, f"{eps:g}", kind if eps else "none", method))
    return lines


def fig6_integrators(quick: bool = False, robust: bool = False) -> list[str]:
    """Table 2: the Fig. 6 switch-time rate jump under different integrators.

    ``robust`` leaves out rtol 1e-12, whose landing point next to the singular state is set by the
    last bits of the linear algebra (1.6e5 rad/s on one machine, 121 on another).
    """
    man = qpsteer.load_maneuver("corner")
    setups: list[tuple[str, dict]] = [
        ("continuous", {}),
        ("continuous", {"rtol": 1e-6, "atol": 1e-8}),
        ("continuous", {"rtol": 1e-12, "atol": 1e-12}),
        ("sampled", {"dt": 0.02}),
        ("sampled", {"dt": 0.01}),
        ("sampled", {"dt": 0.005}),
        ("sampled", {"dt": 0.001}),
    ]
    if quick:
        setups = [setups[0], setups[4]]
    if robust:
        setups = [(method, kw) for method, kw in setups if kw.get("rtol") != 1e-12]
    lines = [
        "| method | settings | m at 0.79 s | peak rate, rad/s | at t, s | time above 6 rad/s, s "
        "| status (cut-off 100 rad/s) |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for method, kw in setups:
        full = qpsteer.simulate(man.array, laws.get("null"), man, method=method, max_rate=1e6, **kw)
        cut = qpsteer.simulate(man.array, laws.get("null"), man, method=method, **kw)
        r = full.max_rate
        i = int(np.argmax(r))
        j = int(np.searchsorted(full.t, 0.79 - 1e-9))
        above = float(np.sum(np.diff(full.t)[r[:-1] > 6.0]))
        settings = ", ".join(f"{k} = {v:g}" for k, v in kw.items()) or "defaults"
        lines.append(
            f"| {method} | {settings} | {full.m[j]:.2g} | {r[i]:.4g} | {full.t[i]:.3f} | {above:.3g} | "
            f"{cut.status} at {cut.t[-1]:.3f} s |"
        )
    return lines


def fig7_forms(quick: bool = False, robust: bool = False) -> list[str]:
    """Table 3: SR + null on the corner with both forms of the null term.

    ``robust`` leaves out lambda n / m under the continuous method: it chatters on the SR
    schedule's switching surface m = 1, and where the integrator stalls (or not) depends on the
    last bits (t = 2.77 s on one machine; it ran to 3 s with 2.41 rad/s on another).
    """
    man = qpsteer.load_maneuver("corner")
    lines = [
        "| null term | method | status | t final, s | min m | max rate, rad/s | max torque error, N m |",
        "|---|---|---|---:|---|---:|---:|",
    ]
    for normalize in (False, True):
        for method in ("continuous", "sampled"):
            if robust and normalize and method == "continuous":
                continue
            traj = qpsteer.simulate(man.array, laws.get("sr+null", normalize=normalize), man, method=method)
            s = traj.summary()
            form = "lambda n / m" if normalize else "lambda n (printed)"
            lines.append(
                f"| {form} | {method} | {s['status']} | {s['t_final']:.3f} | {s['min_m']:.2g} at "
                f"{s['t_min_m']:.2f} s | {s['max_rate']:.3g} | {s['max_torque_error']:.3g} |"
            )
            if quick:
                break
    return lines


def main(argv: list[str] | None = None) -> int:
    """Print the four tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rows (for the tests)")
    args = parser.parse_args(argv)
    for title, table in (
        ("Fig. 5: xy_axis, null law, under the conventions Fig. 1 would fix", fig5_conventions),
        ("Fig. 5: xy_axis, null law, perturbed initial angles", fig5_perturbations),
        ("Fig. 6: corner, null law, the switch-time jump against the integrator", fig6_integrators),
        ("Fig. 7: corner, SR + null, both forms of the null term", fig7_forms),
    ):
        sys.stdout.write(f"\n### {title}\n\n" + "\n".join(table(args.quick)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
