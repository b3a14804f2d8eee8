"""M', M'', N', N'' of the flexible chain (Taylor-mode jets through the Newton-Euler recursion, src_c/flex)
against sympy-differentiated closed forms of the two-link arm of robots.md (arm2 / flex2), 100 random states
and random link parameters. The closed forms are written here from robots.md, independently of the C code."""
import ctypes

import numpy as np
import pytest
import sympy as sp

q1, q2, qd1, qd2, qdd1, qdd2, qddd1, qddd2 = sp.symbols("q1 q2 qd1 qd2 qdd1 qdd2 qddd1 qddd2")
m1, m2, l1, lc1, lc2, I1, I2, g0 = sp.symbols("m1 m2 l1 lc1 lc2 I1 I2 g0")
Q, QD, QDD, QDDD = sp.Matrix([q1, q2]), sp.Matrix([qd1, qd2]), sp.Matrix([qdd1, qdd2]), sp.Matrix([qddd1, qddd2])
PARAMS = (m1, m2, l1, lc1, lc2, I1, I2, g0)


def time_derivative(expr):
    """d/dt along q' = qd, qd' = qdd, qdd' = qddd (chain rule)."""
    return sum((sp.diff(expr, a) * b for a, b in zip([*Q, *QD, *QDD], [*QD, *QDD, *QDDD])), sp.S.Zero)


def closed_forms():
    a1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2) + I1 + I2
    a2 = m2 * l1 * lc2
    a3 = m2 * lc2**2 + I2
    M = sp.Matrix([[a1 + 2 * a2 * sp.cos(q2), a3 + a2 * sp.cos(q2)], [a3 + a2 * sp.cos(q2), a3]])
    C = a2 * sp.sin(q2) * sp.Matrix([[-qd2, -(qd1 + qd2)], [qd1, 0]])
    g = sp.Matrix([(m1 * lc1 + m2 * l1) * g0 * sp.cos(q1) + m2 * lc2 * g0 * sp.cos(q1 + q2),
                   m2 * lc2 * g0 * sp.cos(q1 + q2)])
    N = C * QD + g
    Md = M.applyfunc(time_derivative)
    Mdd = Md.applyfunc(time_derivative)
    Nd = N.applyfunc(time_derivative)
    Ndd = Nd.applyfunc(time_derivative)
    args = (*PARAMS, *Q, *QD, *QDD, *QDDD)
    return {name: sp.lambdify(args, expr, "numpy") for name, expr in
            [("M", M), ("Md", Md), ("Mdd", Mdd), ("N", N), ("Nd", Nd), ("Ndd", Ndd)]}


@pytest.fixture(scope="module")
def oracle():
    return closed_forms()


def c_derivatives(lib, arm, q, qd, qdd, qddd) -> dict:
    arr = lambda x: (ctypes.c_double * len(x))(*x)   # noqa: E731
    out = (ctypes.c_double * 18)()
    assert lib.flex2_derivatives(arr(arm), arr(q), arr(qd), arr(qdd), arr(qddd), out) == 0
    v = np.array(out)
    return {"M": v[0:4].reshape(2, 2), "Md": v[4:8].reshape(2, 2), "Mdd": v[8:12].reshape(2, 2),
            "N": v[12:14], "Nd": v[14:16], "Ndd": v[16:18]}


def test_derivatives_match_sympy_closed_forms(flex_lib, oracle):
    rng = np.random.default_rng(20261215)
    worst = {k: 0.0 for k in oracle}
    for _ in range(100):
        arm = [rng.uniform(0.5, 3.0), rng.uniform(0.5, 3.0), rng.uniform(0.2, 1.0), rng.uniform(0.05, 0.5),
               rng.uniform(0.05, 0.5), rng.uniform(0.01, 0.3), rng.uniform(0.01, 0.3), 9.81]
        q, qd, qdd, qddd = (rng.uniform(-lim, lim, 2) for lim in (3.0, 3.0, 10.0, 30.0))
        got = c_derivatives(flex_lib, arm, q, qd, qdd, qddd)
        for name, f in oracle.items():
            want = np.array(f(*arm, *q, *qd, *qdd, *qddd), dtype=float).reshape(got[name].shape)
            scale = 1.0 + np.max(np.abs(want))
            worst[name] = max(worst[name], float(np.max(np.abs(got[name] - want)) / scale))
    print(worst)
    assert all(w < 1e-12 for w in worst.values()), worst


def test_oracle_is_not_trivial(oracle):
    """The closed forms really vary along the motion (M' and M'' not zero), so the comparison above can fail."""
    args = (1.5, 1.0, 0.45, 0.2, 0.15, 0.12, 0.05, 9.81, 0.5, 0.8, 0.3, -0.7, 1.0, 2.0, 0.5, -0.5)
    assert abs(np.array(oracle["Md"](*args), dtype=float)).max() > 0.01
    assert abs(np.array(oracle["Mdd"](*args), dtype=float)).max() > 0.01
