"""Cross-backend agreement of every generated function of a model.

For each emitted function, at seeded random valid states, four evaluations are
compared:

* ``mpmath``: the spec's SymPy expressions evaluated with mpmath at 30 digits
  (flight times found at 30 digits by the same root selection);
* ``c``: the compiled generated C (impactgen.runtime.cbuild);
* ``casadi``: the generated CasADi functions;
* ``reference``: an independent numerical reference: the generic solve of the raw
  impulse equations of the law the guard declares for resets (paper 1 eq. 10 for
  the energy law; Newton's rule with the raw forms held for a Newton guard:
  verify.reference.reference_reset), RK4 with bisection event location
  for flights and Poincaré maps (then the raw-impulse solve for the reset), and for
  Jacobians central finite differences of the C map and CasADi automatic
  differentiation of the CasADi map.

Numerically integrated models (a flight of kind ``rk_flight``: no closed form) have more
functions, checked by :mod:`verify.agreement_numerical`: the dense eom solve against mpmath's LU
solve, the C DOP853 flight, the impact map (value, Jacobians, batches, sequence) and CasADi's
CVODES flow against SciPy's ``solve_ivp`` (DOP853 at rtol = atol = 1e-13, terminal events on the
guards, then the Python reset) and central differences, at fewer states (that module's
NUMERICAL_STATES and JACOBIAN_STATES; each row states its count).

The contact modes (``NAME_GUARD_contact_force`` and ``NAME_GUARD_contact``, issue 16 §4) are checked
by :mod:`verify.agreement_contact` against a saddle-point (KKT) solve of the constrained dynamics
(at 30 digits, and inside SciPy flights with a terminal event on the contact force).

Errors are relative, max |a - b| / max(1, |b|), against the mpmath value (or the
reference).  Thresholds: ``TOL`` = 1e-10 between mpmath, C and CasADi; ``TOL_ODE`` = 1e-8
against the ODE reference (RK4, step 2e-3, whose global error is ~1e-11 on these flows);
``TOL_FD`` = 1e-6 against finite differences (step 1e-6; 1e-5 for the numerical flows, see
verify.agreement_numerical); ``TOL_SCIPY`` = 1e-9 between the C numerical flight or impact map
and SciPy (issue 15's agreement target); ``TOL_CVODES`` = 1e-7 between CasADi's CVODES flow and
SciPy (CVODES at rtol = atol = 1e-12 is the least accurate integrator: up to 7e-9 measured on
the triple pendulum).  Reported errors are rounded up to a power of ten ("<= 1e-13") so the
committed report does not depend on rounding noise that varies between machines.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import mpmath
import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef

from derive import surfaces
from derive.evaluate import OK, ResetEvaluator
from derive.impact import derive_reset
from derive.model import ImpactModel
from derive.size import lambdify_cse
from derive.specs import FunctionSpec
from derive.tolerances import GUARD_TOL
from impactgen.runtime.cbuild import CLibrary
from impactgen.runtime.codegen import emitted_specs
from verify.agreement_core import (
    DPS,
    TOL,
    TOL_FD,
    TOL_ODE,
    Agreement,
    casadi_call,
    casadi_module,
    flat_outputs,
    rel_error,
)
from verify.reference import (
    RawModel,
    batched_rhs,
    reference_reset,
    relabeled_reset,
    rk4_event_batch,
    sample_impacts,
)


class _MP:
    """mpmath evaluation of a spec at 30 digits."""

    def __init__(self, spec: FunctionSpec) -> None:
        self.spec = spec
        sub = dict(spec.stage)
        ins = [s for a in spec.inputs for s in a.symbols]
        args = ins + ([spec.t] if spec.t is not None else [])
        outs = [surfaces.explicit(e.xreplace(sub)) for o in spec.outputs for e in o.exprs]
        # a foot point on a curved surface at 30 digits too (derive.surfaces: Newton on (S1) in mpmath
        # from the float nearest point), not the float solve the foot function's _imp_ does
        feet = {type(f) for e in outs for f in e.atoms(AppliedUndef) if surfaces.foot_name(f) is not None}
        modules: list[Any] = [{f.__name__: f.impactgen_mpmath for f in feet}, "mpmath"] if feet else ["mpmath"]
        self._out = sp.lambdify(args, outs, modules=modules, cse=lambdify_cse, dummify=True, use_imps=not feet)
        self._cands: Any = None
        if spec.candidates:
            coeffs = [e.xreplace(sub) for c in spec.candidates for e in (*c.coeffs, c.h)]
            self._cands = sp.lambdify(ins, coeffs, modules="mpmath", cse=lambdify_cse, dummify=True)

    def __call__(self, values: Any, target: int | None = None) -> list[Any]:
        with mpmath.workdps(DPS):
            vals = [mpmath.mpf(float(v)) for v in values]
            if self._cands is None:
                return list(self._out(*vals))
            c = self._cands(*vals)
            best = None
            pos = 0
            for cand in self.spec.candidates:
                k = len(cand.coeffs)
                coeffs, h_rel, pos = list(c[pos : pos + k]), c[pos + k], pos + k + 1
                if target is not None and cand.index != target:
                    continue
                if abs(h_rel) < GUARD_TOL:  # a start on the guard is exactly on it (derive.tolerances)
                    coeffs = coeffs[1:]  # p(t) / t
                t = _mp_first_root(coeffs)
                if t is not None and (best is None or t < best):
                    best = t
            assert best is not None
            return list(self._out(*vals, best))


def _mp_first_root(c: list[Any]) -> Any:
    """The first root t > 0 where sum c_k t^k (c0 < 0) rises through 0, at DPS digits: the closed
    forms for degrees 1 and 2 and mpmath's polyroots (all complex roots, then the smallest positive
    real one with a positive slope) for higher degrees, independent of derive/polyroots.py."""
    while len(c) > 1 and c[-1] == 0:
        c = c[:-1]
    d = len(c) - 1
    if d == 0:
        return None
    if d == 1:
        t = -c[0] / c[1]
        return t if t > 0 else None
    if d == 2:
        c0, c1, c2 = c
        disc = c1 * c1 - 4 * c0 * c2
        if disc < 0:
            return None
        sq = mpmath.sqrt(disc)
        t = -2 * c0 / (c1 + sq) if c1 >= 0 else (-c1 + sq) / (2 * c2)
        return t if t > 0 else None
    roots = mpmath.polyroots(c[::-1], maxsteps=200, extraprec=2 * DPS * 4)
    slope = [k * c[k] for k in range(1, d + 1)]
    best = None
    for r in roots:
        if abs(mpmath.im(r)) > mpmath.mpf(10) ** (-DPS // 2) or mpmath.re(r) <= 0:
            continue
        t = mpmath.re(r)
        if mpmath.polyval(slope[::-1], t) > 0 and (best is None or t < best):
            best = t
    return best


def check_model(
    model: ImpactModel,
    directory: Path,
    lib: CLibrary,
    *,
    n_states: int = 1000,
    seed: int = 20261213,
    progress: Callable[[str], None] | None = None,
) -> list[Agreement]:
    """Agreement records for every emitted function of ``model`` (generated into ``directory``)."""
    cas = casadi_module(directory, model.name).functions()
    p = np.array(model.parameter_values)
    rng = np.random.default_rng(seed)
    out: list[Agreement] = []
    specs = {s.name: s for s in emitted_specs(model)}

    # Valid impact states per guard, shared by the functions of that guard; functions
    # that reject some (e.g. a return map that reaches the other edge first) draw more.
    cache: dict[tuple[str, int], list] = {}

    def impacts_batch(guard: str, k: int) -> list:
        if (guard, k) not in cache:
            cache[(guard, k)] = sample_impacts(
                model, guard, n_states, seed=seed + 7919 * k, with_time=model.time is not None
            )
        return cache[(guard, k)]

    impacts = {g.name: impacts_batch(g.name, 0) for g in model.guards}
    shared: dict[str, Any] = {}  # return-map states and ODE flights, shared by a guard's functions

    def record(name: str, backends: list[str], states: int, errs: dict[str, float], limits: dict[str, float]) -> None:
        out.append(Agreement(model.name, name, backends, states, errs, limits))

    for k, (name, spec) in enumerate(specs.items()):
        if progress is not None:
            progress(f"verify {model.name}: {name} ({k + 1}/{len(specs)})")
        if spec.kind in ("solve", "rk_flight"):
            from verify import agreement_numerical as num  # it builds on this module's records

            if spec.kind == "solve":
                out.append(num.check_solve(model, spec, lib, cas, n_states, p, rng))
            else:
                out.extend(num.check_rk_flight(model, spec, lib, cas, n_states, p, seed, progress))
            continue
        if spec.kind == "contact_flight" or name.endswith("_contact_force"):
            from verify import agreement_contact as contact  # it builds on this module's records

            if spec.kind == "contact_flight":
                out.append(contact.check_contact_flight(model, spec, lib, p, rng, n_states))
            else:
                out.append(contact.check_contact_force(model, spec, lib, cas, n_states, p, rng))
            continue
        if not spec.inputs:
            continue  # constants (NAME_tolerances): compared bit for bit in tests/derive/test_tolerances.py
        mp = _MP(spec)
        if spec.kind == "expr":
            guard = next((g.name for g in model.guards if name.startswith(f"{model.name}_{g.name}_")), None)
            e_c, e_ca, e_ref, count = 0.0, 0.0, 0.0, 0
            if name.endswith("_reset"):
                assert guard is not None
                raw = RawModel(model, guard)
                for q, v, u, ud, *clock in impacts[guard]:  # (and the impact time t, a model in t)
                    args = [q, v, u, ud, *clock, p]
                    ref_mp = np.array([float(x) for x in mp(np.concatenate(args))])
                    c = lib.call(name, *args)
                    assert c.status == OK
                    e_c = max(e_c, rel_error(flat_outputs(c.outputs), ref_mp))
                    if name in cas:
                        e_ca = max(e_ca, rel_error(casadi_call(cas[name], args), ref_mp))
                    t_hit = float(clock[0][0]) if clock else 0.0
                    qp, vp = relabeled_reset(raw, q, v, u, ud, p, t_hit)  # the law the guard declares
                    # (the relabelled velocities, then R(q), where the guard has a position map)
                    e_ref = max(e_ref, rel_error(np.concatenate([vp, qp]) if raw.relabels else vp, ref_mp))
                    count += 1
                # (a reset read at a foot point on a curved surface has no CasADi twin: codegen.casadi_specs)
                ca_ok = name in cas
                record(
                    name,
                    ["mpmath", "c", *(["casadi"] if ca_ok else []), "raw-impulse-solve"],
                    count,
                    {
                        "c vs mpmath": e_c,
                        **({"casadi vs mpmath": e_ca} if ca_ok else {}),
                        "raw-impulse-solve vs mpmath": e_ref,
                    },
                    {
                        "c vs mpmath": TOL,
                        **({"casadi vs mpmath": TOL} if ca_ok else {}),
                        "raw-impulse-solve vs mpmath": TOL,
                    },
                )
                continue
            for _ in range(n_states):
                args = [rng.uniform(-1.5, 1.5, a.size) if a.name != "p" else p for a in spec.inputs]
                ref_mp = np.array([float(x) for x in mp(np.concatenate(args))])
                c = lib.call(name, *args)
                assert c.status == OK
                e_c = max(e_c, rel_error(flat_outputs(c.outputs), ref_mp))
                if name in cas:
                    e_ca = max(e_ca, rel_error(casadi_call(cas[name], args), ref_mp))
                count += 1
            ca_ok = name in cas  # (a function of a foot point on a curved surface has none)
            record(
                name,
                ["mpmath", "c", *(["casadi"] if ca_ok else [])],
                count,
                {"c vs mpmath": e_c, **({"casadi vs mpmath": e_ca} if ca_ok else {})},
                {"c vs mpmath": TOL, **({"casadi vs mpmath": TOL} if ca_ok else {})},
            )
        elif spec.kind == "flight":
            targets = [c.guard for c in spec.candidates]
            start = targets[0]
            reset = ResetEvaluator(derive_reset(model, start), p)
            raw_start = RawModel(model, start)
            ins: list[tuple] = []
            for k in range(30):
                for q, v, u, ud in impacts_batch(start, k):
                    rr = reset(q, v, u, ud)
                    assert rr.qd_plus is not None
                    q0, jr = raw_start.position_map(q, p)  # (a relabelling guard: the start is R(q))
                    v0 = jr @ rr.qd_plus
                    if lib.call(name, q0, v0, u, p).status == OK:
                        ins.append((q0, v0, u))
                if len(ins) >= n_states:
                    break
            ins = ins[:n_states]
            e_c = e_ca = 0.0
            mp_vals = []
            for q, vp, u in ins:
                ref_mp = np.array([float(x) for x in mp(np.concatenate([q, vp, u, p]))])
                mp_vals.append(ref_mp)
                e_c = max(e_c, rel_error(flat_outputs(lib.call(name, q, vp, u, p).outputs), ref_mp))
                if name in cas:
                    e_ca = max(e_ca, rel_error(casadi_call(cas[name], [q, vp, u, p]), ref_mp))
            e_ode = _ode_flight_error(model, targets, ins, mp_vals, p)
            # Flights through a guard of degree >= 3 in t have no CasADi twin (codegen.casadi_specs).
            errs = {"c vs mpmath": e_c, "ode vs mpmath": e_ode}
            tols = {"c vs mpmath": TOL, "ode vs mpmath": TOL_ODE}
            if name in cas:
                errs["casadi vs mpmath"], tols["casadi vs mpmath"] = e_ca, TOL
            backends = ["mpmath", "c", *(["casadi"] if name in cas else []), "ode-rk4-events"]
            record(name, backends, len(ins), errs, tols)
            if not ins:
                out[-1].reason = f"no sampled post-impact flight from {start} (30 batches) reaches a guard"
        else:
            rows = _check_poincare(model, spec, mp, lib, cas, impacts_batch, n_states, p, rng, shared)
            for row in rows:
                if not row.run and not row.reason:
                    row.reason = (
                        "no sampled post-impact state (60 batches of impacts on its guard) returns to the guard "
                        "first, so the map is never evaluated"
                    )
            out.extend(rows)
    return out


def _ode_flight_error(
    model: ImpactModel, targets: list[str], ins: list[tuple], mp_vals: list[np.ndarray], p: np.ndarray
) -> float:
    """RK4 with bisection event location against the mpmath flight (first of ``targets``)."""
    if not ins:
        return 0.0
    n = len(model.coordinates)
    rhs = batched_rhs(model, p)
    hs = [sp.lambdify([*model.coordinates, *model.controls, *model.parameters], model.guard(t).h) for t in targets]
    z0 = np.array([np.concatenate([q, v]) for q, v, _ in ins])
    us = np.array([u for _, _, u in ins]) if model.controls else np.zeros((len(ins), 0))

    def guard(z: np.ndarray, rows: np.ndarray) -> np.ndarray:
        ur = us[rows].T
        vals = np.stack(
            [np.broadcast_to(np.asarray(h(*z[:, :n].T, *ur, *p), dtype=float), z.shape[:1]) for h in hs], axis=1
        )
        return vals.max(axis=1)  # inside all guards iff max < 0

    # Integrate long enough for the longest flight (a GUARD_flight ignores the other guards,
    # so some flights are long); the horizon is a bound, not used in the comparison.
    horizon = 1.1 * max(float(r[0]) for r in mp_vals) + 1.0
    t_hit, z_hit = rk4_event_batch(rhs, guard, z0, dt=2e-3, t_max=horizon)
    worst = 0.0
    for i, ref in enumerate(mp_vals):
        worst = max(worst, rel_error(np.concatenate([[t_hit[i]], z_hit[i]]), ref))
    return worst


def _check_poincare(
    model: ImpactModel,
    spec: FunctionSpec,
    mp: _MP,
    lib: CLibrary,
    cas: dict[str, ca.Function],
    impacts_batch: Callable[[str, int], list],
    n_states: int,
    p: np.ndarray,
    rng: np.random.Generator,
    shared: dict[str, Any] | None = None,
) -> list[Agreement]:
    """The agreement rows of one return-map function.  ``shared`` (one dict per model) lets the
    return time reuse the return map's states and ODE flights: the time is checked on the very
    states and event times of the map's check."""
    from derive.poincare import PoincareMap

    shared = {} if shared is None else shared

    assert spec.target is not None
    guard = model.guards[spec.target].name
    pm = PoincareMap(model, [guard])
    sec = pm.section
    assert sec is not None
    keep = [i for i, c in enumerate(model.coordinates) if c != sec.eliminate]
    reset = ResetEvaluator(derive_reset(model, guard), p)
    nu = len(model.controls)
    # The map, its Jacobians (jac_x, jac_u), its return time and the time's gradient (in x and
    # the controls): the derivatives are checked against central differences of their base.
    is_step = spec.name.endswith("_step")
    if is_step:
        base_name, wrt = spec.name.removesuffix("_step"), ""
    elif spec.name.endswith("_time_grad"):
        base_name, wrt = spec.name.removesuffix("_grad"), "xu"
    elif spec.name.endswith(("_jac_x", "_jac_u")):
        base_name, wrt = spec.name.rsplit("_jac_", 1)[0], spec.name[-1]
    else:
        base_name, wrt = spec.name, ""
    is_jac = bool(wrt)
    is_time = spec.name.endswith(("_time", "_time_grad"))
    states: list[list] = []
    fds: list[np.ndarray] = []  # the central differences of each kept state (computed once)
    reuse = (is_step or spec.name.endswith("_time")) and f"states:{guard}" in shared
    if reuse:
        states = [a for a in shared[f"states:{guard}"] if lib.call(spec.name, *a).status == OK]
    for k in range(0 if reuse else 60):
        for q, v, u, ud in impacts_batch(guard, k):
            rr = reset(q, v, u, ud)
            assert rr.qd_plus is not None
            x = np.concatenate([q[keep], rr.qd_plus])
            # The next impact's controls differ from the previous ones, so that the map is
            # smooth in every control (at equal controls it is one-sided in u_prev).
            u_next = u + rng.uniform(-0.02, 0.02, nu)
            args = [x, u, u_next, rng.normal(size=nu) * 0.2, p]
            if lib.call(spec.name, *args).status != OK:
                continue
            if is_jac:
                fd = _fd_jacobian(lib, base_name, args, wrt)
                if not np.all(np.isfinite(fd)):
                    continue  # a finite-difference neighbour leaves the map's domain
                fds.append(fd)
            states.append(args)
        if len(states) >= n_states:
            break
    states = states[:n_states]
    e_c = e_ca = e_fd = e_ad = 0.0
    refs: list[np.ndarray] = []
    for i, args in enumerate(states):
        ref_mp = np.array([float(v) for v in mp(np.concatenate(args), target=spec.target)])
        refs.append(ref_mp)
        c = lib.call(spec.name, *args)
        e_c = max(e_c, rel_error(flat_outputs(c.outputs), ref_mp))
        if spec.name in cas:
            e_ca = max(e_ca, rel_error(casadi_call(cas[spec.name], args), ref_mp))
        if is_jac:
            e_fd = max(e_fd, rel_error(fds[i], ref_mp))
            if base_name in cas:
                e_ad = max(e_ad, rel_error(_ad_jacobian(cas[base_name], args, wrt), ref_mp))
    if is_step:
        return [_step_agreement(model, spec, lib, cas, states, refs, e_c, e_ca)]
    if spec.name not in cas:
        # A return map through a guard of degree >= 3 in t has no CasADi twin (codegen.casadi_specs).
        errs = {"c vs mpmath": e_c}
        tols = {"c vs mpmath": TOL}
        if is_jac:
            errs["central differences of C vs mpmath"], tols["central differences of C vs mpmath"] = e_fd, TOL_FD
        return [
            Agreement(
                model.name,
                spec.name,
                ["mpmath", "c", *(["finite-differences"] if is_jac else [])],
                len(states),
                errs,
                tols,
            )
        ]
    if is_jac:
        return [
            Agreement(
                model.name,
                spec.name,
                ["mpmath", "c", "casadi", "finite-differences", "casadi-ad"],
                len(states),
                {
                    "c vs mpmath": e_c,
                    "casadi vs mpmath": e_ca,
                    "central differences of C vs mpmath": e_fd,
                    "casadi AD vs mpmath": e_ad,
                },
                {
                    "c vs mpmath": TOL,
                    "casadi vs mpmath": TOL,
                    "central differences of C vs mpmath": TOL_FD,
                    "casadi AD vs mpmath": TOL,
                },
            )
        ]
    if not is_jac and not is_time:
        shared[f"states:{guard}"] = states
    e_ode = _ode_poincare_error(
        model,
        guard,
        states,
        [np.array([float(v) for v in mp(np.concatenate(a), target=spec.target)]) for a in states],
        sec,
        p,
        time=is_time,
        shared=shared,
    )
    method, key = (
        ("ode-rk4-events", "ode event time vs mpmath")
        if is_time
        else ("ode-rk4-events+raw-impulse-solve", "ode+raw solve vs mpmath")
    )
    return [
        Agreement(
            model.name,
            spec.name,
            ["mpmath", "c", "casadi", method],
            len(states),
            {"c vs mpmath": e_c, "casadi vs mpmath": e_ca, key: e_ode},
            {"c vs mpmath": TOL, "casadi vs mpmath": TOL, key: TOL_ODE},
        )
    ]


def _step_agreement(
    model: ImpactModel,
    spec: FunctionSpec,
    lib: CLibrary,
    cas: dict[str, ca.Function],
    states: list[list],
    refs: list[np.ndarray],
    e_c: float,
    e_ca: float,
) -> Agreement:
    """The fused ``_poincare_step``: C (and CasADi) against mpmath, and the five separate C
    functions it fuses (each checked on its own against ODE event location or central
    differences) against the same mpmath values, output by output."""
    base = spec.name.removesuffix("_step")
    suffix = {"x_next": "", "J_x": "_jac_x", "J_u": "_jac_u", "t_return": "_time", "g": "_time_grad"}
    e_parts = 0.0
    for args, ref_mp in zip(states, refs, strict=True):
        parts = []
        for o in spec.outputs:
            c = lib.call(base + suffix[o.name], *args)
            assert c.status == OK
            parts.append(flat_outputs(c.outputs))
        e_parts = max(e_parts, rel_error(np.concatenate(parts), ref_mp))
    key = "separate C functions vs mpmath"
    errs = {"c vs mpmath": e_c, key: e_parts}
    tols = {"c vs mpmath": TOL, key: TOL}
    if spec.name in cas:
        errs["casadi vs mpmath"], tols["casadi vs mpmath"] = e_ca, TOL
    backends = ["mpmath", "c", *(["casadi"] if spec.name in cas else []), "c-separate-functions"]
    return Agreement(model.name, spec.name, backends, len(states), errs, tols)


def _fd_jacobian(lib: CLibrary, name: str, args: list, wrt: str, step: float = 1e-6) -> np.ndarray:
    """Central differences of the C function ``name``, Richardson-extrapolated over the steps h and
    h/2 ((4 D(h/2) - D(h)) / 3, truncation O(h^4)), so that the check is not limited by the third
    derivatives near grazing flights."""

    def f(a: list) -> np.ndarray:
        r = lib.call(name, *a)
        return (
            flat_outputs(r.outputs) if r.status == OK else np.full(sum(np.size(v) for v in r.outputs.values()), np.nan)
        )

    def central(k: int, i: int, h: float) -> np.ndarray:
        plus = [np.array(a, dtype=float).copy() for a in args]
        minus = [np.array(a, dtype=float).copy() for a in args]
        plus[k][i] += h
        minus[k][i] -= h
        return (f(plus) - f(minus)) / (2 * h)

    cols = []
    idx = {"x": [0], "u": [1, 2, 3], "xu": [0, 1, 2, 3]}[wrt]
    for k in idx:
        for i in range(np.size(args[k])):
            cols.append((4 * central(k, i, step / 2) - central(k, i, step)) / 3)
    return np.column_stack(cols).ravel()


def _ad_jacobian(f: ca.Function, args: list, wrt: str) -> np.ndarray:
    syms = [ca.SX.sym(f"a{i}", np.size(a)) for i, a in enumerate(args)]
    outx = f(*syms)
    ws = [syms[i] for i in {"x": [0], "u": [1, 2, 3], "xu": [0, 1, 2, 3]}[wrt]]
    jac = ca.jacobian(outx, ca.vertcat(*ws))
    g = ca.Function("g", syms, [jac])
    return np.array(g(*args), dtype=float).ravel()


def _ode_poincare_error(
    model: ImpactModel,
    guard: str,
    states: list,
    mp_vals: list[np.ndarray],
    sec: Any,
    p: np.ndarray,
    time: bool = False,
    shared: dict[str, Any] | None = None,
) -> float:
    """Lift, RK4 flight with events to the guard (all states in one batch), raw-impulse
    reset, reduce; against mpmath (``time``: the event time against the return time).  The
    flights of a state list already integrated (``shared``) are reused."""
    if not states:
        return 0.0
    shared = {} if shared is None else shared
    n = len(model.coordinates)
    lift = sp.lambdify(
        [*sec.state, *model.controls, *model.parameters],
        [sec.solution if c == sec.eliminate else c for c in model.coordinates] + list(model.velocities),
    )
    raw = RawModel(model, guard)
    rhs = batched_rhs(model, p)
    h = sp.lambdify([*model.coordinates, *model.controls, *model.parameters], model.guard(guard).h)
    keep = [i for i, c in enumerate(model.coordinates) if c != sec.eliminate] + list(range(n, 2 * n))
    z0 = np.array([np.array(lift(*a[0], *a[1], *p), dtype=float) for a in states])
    us = np.array([np.asarray(a[2], dtype=float) for a in states]).reshape(len(states), -1)

    def g(z: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return np.broadcast_to(np.asarray(h(*z[:, :n].T, *us[rows].T, *p), dtype=float), z.shape[:1]).copy()

    key = (
        f"ode:{guard}:"
        + hashlib.sha256(b"".join(np.asarray(a[k]).tobytes() for a in states for k in range(4))).hexdigest()
    )
    if key not in shared:
        shared[key] = rk4_event_batch(rhs, g, z0, dt=2e-3, t_max=20.0)
    t_hit, z_hit = shared[key]
    worst = 0.0
    for i, (args, ref) in enumerate(zip(states, mp_vals, strict=True)):
        if not np.isfinite(t_hit[i]):
            return float("inf")
        if time:
            worst = max(worst, rel_error(np.array([t_hit[i]]), ref))
            continue
        q1, v1 = z_hit[i, :n], z_hit[i, n:]
        vp, _, _ = reference_reset(raw, q1, v1, args[2], args[3], p)
        worst = max(worst, rel_error(np.concatenate([q1, vp])[keep], ref))
    return worst
