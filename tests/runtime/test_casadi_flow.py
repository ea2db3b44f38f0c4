"""CasADi's flow of numerically integrated models (issue 15, section 5): NAME_flow(T, z0, u, p)
against SciPy's DOP853 (an independent integrator), its sensitivities against central
differences of SciPy, and the serialised function against the module's."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import derive
from derive.zoo import n_link_pendulum
from impactgen.runtime import codegen
from tests.paths import TESTS
from tests.rk_helpers import Reference
from verify.agreement_core import casadi_module

MODELS = TESTS / "models"


def _scipy_flow(ref: Reference, z0: np.ndarray, t: float, p: np.ndarray) -> np.ndarray:
    sol = solve_ivp(lambda _t, z: ref.rhs(z, list(p)), (0.0, t), z0, method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1]


@pytest.mark.parametrize("which", ["chain3_wall", "pendulum_4"])
def test_flow_against_scipy(which: str, tmp_path: Path) -> None:
    model = n_link_pendulum(4) if which == "pendulum_4" else derive.load(MODELS / f"{which}.toml")
    out = tmp_path / model.name
    codegen.write_atomic(codegen.render(model), out)
    flow = casadi_module(out, model.name).functions()[f"{model.name}_flow"]
    saved = ca.Function.load(str(out / "casadi" / f"{model.name}_flow.casadi"))
    ref = Reference(model)
    p = np.array(model.parameter_values)
    n = len(model.coordinates)
    rng = np.random.default_rng(4)
    u = np.zeros(len(model.controls))
    for t in (0.3, 1.1):
        z0 = np.concatenate([rng.uniform(-0.5, 0.5, n), rng.normal(size=n)])
        got = np.array(flow(t, z0, u, p)).ravel()
        want = _scipy_flow(ref, z0, t, p)
        assert np.max(np.abs(got - want)) <= 1e-8 * (1 + np.max(np.abs(want)))
        np.testing.assert_array_equal(np.array(saved(t, z0, u, p)).ravel(), got)
    # Sensitivities through CVODES: d z(T) / d (T, z0) against central differences of SciPy.
    t_sym, z_sym = ca.MX.sym("T"), ca.MX.sym("z0", 2 * n)
    jac = ca.Function("j", [t_sym, z_sym], [ca.jacobian(flow(t_sym, z_sym, u, p), ca.vertcat(t_sym, z_sym))])
    z0 = np.concatenate([rng.uniform(-0.5, 0.5, n), rng.normal(size=n)])
    j = np.array(jac(0.7, z0))
    fd = np.empty_like(j)
    eps = 1e-6
    fd[:, 0] = (_scipy_flow(ref, z0, 0.7 + eps, p) - _scipy_flow(ref, z0, 0.7 - eps, p)) / (2 * eps)
    for k in range(2 * n):
        e = np.zeros(2 * n)
        e[k] = eps
        fd[:, 1 + k] = (_scipy_flow(ref, z0 + e, 0.7, p) - _scipy_flow(ref, z0 - e, 0.7, p)) / (2 * eps)
    assert np.max(np.abs(j - fd)) <= 1e-6 * max(1.0, np.max(np.abs(fd)))
