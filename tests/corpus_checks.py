"""Independent references for the acceptance corpus (tests/models/, tests/verify/test_corpus.py).

Nothing here uses impactgen's derivations: a model file is read with ``tomllib``, its
strings are turned into SymPy expressions by impactgen's whitelist parser
(:func:`derive.expr.parse_expression`: reading text only, no mechanics; model files are
never executed) with every declared name bound to a real symbol, and

* the flight is the Euler–Lagrange ODE formed here from the Lagrangian,
  d/dt dL/dq_dot - dL/dq = 0, i.e. M(q) q_ddot = dL/dq - (d(dL/dq_dot)/dq) q_dot with
  M the velocity Hessian, integrated by SciPy's ``solve_ivp`` (DOP853) with terminal
  events on every guard (h crossing 0 upward);
* the reset is a generic ``scipy.optimize.root`` solve of the raw impulse conditions
  at the pre-impact state, unknowns (q_dot^+, eps, lam):

      M (q_dot^+ - q_dot^-) = eps a^T + R^T lam          (impulse)
      energy law:  C_g q_dot^+ = 0,  E^+ - E^- = -eps b   (paper 1, eq. 10)
      Newton law:  C q_dot^+ = 0,    a q_dot^+ + b = -e (a q_dot^- + b)

  with a = dh/dq, b = h_u u_dot, C the declared forms and C_g = C o pi_g their lift by
  the M-orthogonal projection onto ker dh (paper 1 §III; the impulse rows R are C_g, whose
  span with a is that of C).  The energy balance has two roots: the one whose velocity
  leaves the guard is kept.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import sympy as sp
from scipy.integrate import solve_ivp
from scipy.optimize import root

from derive.expr import parse_expression
from verify.agreement_core import rel_error

#: max |a - b| / max(1, max |b|): relative for large values, absolute near zero (verify's measure).
rel_err = rel_error


@dataclass
class Flight:
    """The first guard reached: its index, the time and the pre-impact state."""

    guard: int
    t: float
    q: np.ndarray
    qd: np.ndarray


class Reference:
    """A model file's mechanics and guards, derived here independently of impactgen.

    Args:
        path: the TOML model file.
    """

    def __init__(self, path: Path) -> None:
        data = tomllib.loads(Path(path).read_text())
        self.name: str = data["name"]
        self.coords = [str(c) for c in data["coordinates"]]
        self.controls = [str(c) for c in data.get("controls", [])]
        self.param_names = list(data.get("parameters", {}))
        self.defaults = np.array([float(v) for v in data.get("parameters", {}).values()])
        names = [*self.coords, *(f"{c}_dot" for c in self.coords), *self.controls, *self.param_names]
        table = {n: sp.Symbol(n, real=True) for n in names}
        q = [table[c] for c in self.coords]
        qd = [table[f"{c}_dot"] for c in self.coords]
        u = [table[c] for c in self.controls]
        p = [table[c] for c in self.param_names]

        def parse(text: object) -> sp.Expr:
            return parse_expression(str(text), table, key="corpus", source=str(path))

        lag = parse(data["lagrangian"])
        n = len(q)
        self.n, self.nu = n, len(u)
        momentum = sp.Matrix([sp.diff(lag, v) for v in qd])
        mass = momentum.jacobian(qd)
        rhs = sp.Matrix([sp.diff(lag, c) for c in q]) - momentum.jacobian(q) * sp.Matrix(qd)
        energy = (sp.Matrix(qd).T * momentum)[0] - lag
        state = [*q, *qd, *p]
        self._mass = sp.lambdify(state, mass, "numpy")
        self._rhs = sp.lambdify(state, rhs, "numpy")
        self._energy = sp.lambdify(state, energy, "numpy")
        self.guard_names: list[str] = []
        self._h: list[Any] = []
        self._a: list[Any] = []
        self._hu: list[Any] = []
        self._forms: list[Any] = []
        self._restitution: list[Any] = []
        gargs = [*q, *u, *p]
        for g in data["guards"]:
            h = parse(g["h"])
            self.guard_names.append(str(g["name"]))
            self._h.append(sp.lambdify(gargs, h, "numpy"))
            self._a.append(sp.lambdify(gargs, sp.Matrix([h]).jacobian(q), "numpy"))
            self._hu.append(sp.lambdify(gargs, sp.Matrix([h]).jacobian(u), "numpy") if u else None)
            forms = [[parse(f.get(c, 0)) for c in self.coords] for f in g.get("constraints", [])]
            self._forms.append(sp.lambdify(gargs, sp.Matrix(forms), "numpy") if forms else None)
            law = g.get("law", "energy")
            self._restitution.append(sp.lambdify(p, parse(g["restitution"]), "numpy") if law == "newton" else None)

    # ------------------------------------------------------------------ data

    def params(self, **overrides: float) -> np.ndarray:
        """The default parameter vector with some values replaced by name."""
        out = self.defaults.copy()
        for k, v in overrides.items():
            out[self.param_names.index(k)] = v
        return out

    def mass(self, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        return np.asarray(self._mass(*q, *np.zeros(self.n), *p), dtype=float).reshape(self.n, self.n)

    def accel(self, q: np.ndarray, qd: np.ndarray, p: np.ndarray) -> np.ndarray:
        m = self.mass(q, p)
        f = np.asarray(self._rhs(*q, *qd, *p), dtype=float).reshape(self.n)
        return np.linalg.solve(m, f)

    def energy(self, q: np.ndarray, qd: np.ndarray, p: np.ndarray) -> float:
        return float(self._energy(*q, *qd, *p))

    def h(self, i: int, q: np.ndarray, u: np.ndarray, p: np.ndarray) -> float:
        return float(self._h[i](*q, *u, *p))

    def dh(self, i: int, q: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        return np.asarray(self._a[i](*q, *u, *p), dtype=float).reshape(self.n)

    # ---------------------------------------------------------------- flight

    def flight(
        self,
        q0: npt.ArrayLike,
        qd0: npt.ArrayLike,
        u: npt.ArrayLike,
        p: np.ndarray,
        *,
        t_max: float = 100.0,
        tol: float = 1e-12,
    ) -> Flight | None:
        """Integrate until the first guard is reached from below (None: no guard by t_max)."""
        n = self.n
        uu = np.asarray(u, dtype=float)

        def f(_t: float, z: np.ndarray) -> np.ndarray:
            return np.concatenate([z[n:], self.accel(z[:n], z[n:], p)])

        events = []
        for i in range(len(self._h)):

            def ev(_t: float, z: np.ndarray, i: int = i) -> float:
                return self.h(i, z[:n], uu, p)

            ev.terminal, ev.direction = True, 1.0  # type: ignore[attr-defined]
            events.append(ev)
        z0 = np.concatenate([np.asarray(q0, dtype=float), np.asarray(qd0, dtype=float)])
        sol = solve_ivp(f, (0.0, t_max), z0, method="DOP853", events=events, rtol=tol, atol=tol)
        hits = [(float(t[0]), i) for i, t in enumerate(sol.t_events) if t.size]
        if not hits:
            return None
        t, i = min(hits)
        z = sol.y_events[i][0]
        return Flight(i, t, z[:n].copy(), z[n:].copy())

    # ----------------------------------------------------------------- reset

    def reset(
        self, i: int, q: np.ndarray, qd_minus: np.ndarray, u: npt.ArrayLike, ud: npt.ArrayLike, p: np.ndarray
    ) -> np.ndarray:
        """The post-impact velocity on guard i by a generic root solve of the raw conditions."""
        n = self.n
        uu, uud = np.asarray(u, dtype=float), np.asarray(ud, dtype=float)
        m = self.mass(q, p)
        a = self.dh(i, q, uu, p)
        b = float(np.asarray(self._hu[i](*q, *uu, *p), dtype=float).reshape(self.nu) @ uud) if self._hu[i] else 0.0
        forms = (
            np.asarray(self._forms[i](*q, *uu, *p), dtype=float).reshape(-1, n)
            if self._forms[i] is not None
            else np.zeros((0, n))
        )
        grad = np.linalg.solve(m, a)
        lifted = forms - np.outer(forms @ grad, a) / (a @ grad)
        e = None if self._restitution[i] is None else float(self._restitution[i](*p))
        held = lifted if e is None else forms
        k = forms.shape[0]
        sigma = a @ qd_minus + b
        e_minus = 0.5 * qd_minus @ m @ qd_minus
        scale = max(1.0, float(np.abs(qd_minus).max()))

        def eqs(z: np.ndarray) -> np.ndarray:
            v, eps, lam = z[:n], z[n], z[n + 1 :]
            impulse = m @ (v - qd_minus) - eps * a - lifted.T @ lam
            normal = (0.5 * v @ m @ v - e_minus + eps * b) / scale if e is None else a @ v + b + e * sigma
            return np.concatenate([impulse, held @ v, [normal]])

        # Starts from the velocity reversal and the Euclidean mirror image of q_dot^- with impulses
        # of both signs: generic guesses, none the closed form.  Keep the first separating root.
        mirror = qd_minus - 2 * (a @ qd_minus) / (a @ a) * a
        best: np.ndarray | None = None
        for v0 in (-qd_minus, mirror, np.zeros(n), qd_minus):
            for eps0 in (-1.0, -10.0, 1.0, -0.1):
                z0 = np.concatenate([v0, [eps0 * scale], np.zeros(k)])
                sol = root(eqs, z0, method="hybr", options={"xtol": 1e-15})
                res = np.max(np.abs(eqs(sol.x)))
                if res > 1e-11 * scale:
                    continue
                v = sol.x[:n]
                if e is not None or a @ v + b < 0:
                    best = v
                    break
            if best is not None:
                break
        if best is None:
            raise AssertionError(f"{self.name}: the generic impulse solve found no separating root")
        return best
