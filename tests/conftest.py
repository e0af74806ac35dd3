"""Shared fixtures: the paper rig, built once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from wdpss_opt import Robot

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
PAPER = PROBLEMS / "wdpss8_paper.toml"
LITERAL = PROBLEMS / "wdpss8_paper_literal.toml"


def clarabel(P, q, G, h, Aeq, beq):
    """min 1/2 z'Pz + q'z s.t. G z <= h, Aeq z = beq by Clarabel (interior point, through
    qpsolvers), tight tolerances: the independent reference of the QP solvers' tests."""
    import numpy as np
    import scipy.sparse as sp
    from qpsolvers import solve_qp

    z = solve_qp(
        sp.csc_matrix(P),
        np.asarray(q, dtype=float),
        sp.csc_matrix(G),
        np.asarray(h, dtype=float),
        sp.csc_matrix(Aeq),
        np.asarray(beq, dtype=float),
        solver="clarabel",
        tol_gap_abs=1e-12,
        tol_gap_rel=1e-12,
        tol_feas=1e-12,
    )
    assert z is not None, "Clarabel found no solution: the reference QP is missing"
    return z


def clarabel_qp(qp):
    """:func:`clarabel` on an OSQP-form QP (``l <= A z <= u``, ``P``, ``q``: an MPC's
    ``qp_data()``): the rows with ``l == u`` as equalities, both sides of the rest."""
    import numpy as np
    import scipy.sparse as sp

    eq = qp.l == qp.u
    A = sp.csr_matrix(qp.A)
    G = sp.vstack([A[~eq], -A[~eq]])
    h = np.r_[qp.u[~eq], -qp.l[~eq]]
    return clarabel(qp.full_P(), qp.q, G, h, A[eq], qp.l[eq])


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot.from_file(PAPER)
