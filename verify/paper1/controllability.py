"""Paper 1's controllability map (Clark & Kassabova, §V.A, Table 1, Figs. 3 and 4) on the generated C.

The problem (§V.A): the disk of §V starts at rest at (x, y, θ) = (0, 1, 0); for each desired final
angle θ_f and total time T of Table 1's grid, find the least number of bounces n ∈ {0, …, 5} for
which table tilts u_k and heights v_k (the built-in ``bouncing_disk``'s controls, guard
h = x sin u − y cos u + R + v of §V, rolling impact law (9)-(10) with u̇ = v̇ = 0) bring it back
with an error E = ⟨q, A q⟩ < 1e-2, A = diag(1, 1, 50, 5).

Readings (a :class:`Reading`, one switch, ``--reading`` on the command line)
---------------------------------------------------------------------------
The paper leaves two things open, and both are a field of :class:`Reading`:

* ``final_state``: ``"apex"`` (the default) — the run ends at the apex after the last impact
  (the disk "ends at rest" in the vertical), and T_f in (T_f − T)² is that apex's time; with no
  bounce the start is the apex (T_f = 0).  ``"time_T"`` — the state at time T (T_f = T, the time
  term vanishes), accepted only if the last impact happens before T.
* ``error_form``: ``"quartic"`` (the default, the formula as printed: q holds the squared
  residuals, so E = Σ A_i r_i⁴) or ``"quadratic"`` (E = Σ A_i r_i²).

Between impacts the table moves to its next pose while the disk is at the top of its flight (the
apex): bounce k starts at the k-th apex with the table at c_k = (u_k, v_k), which must lie below
the disk there.  θ is not wrapped (§V.A: "θ = 0 is not identified with θ = 2π").

The solver
----------
Each bounce is one call of the generated fused return-map step ``bouncing_disk_table_poincare_step``
(the map with its Jacobians ``jac_x`` and ``jac_u``, the return time and its gradient, from one
flight) from the apex, lifted onto a virtual level table through it (u_prev = (0, y_apex − R),
which lifts the section state exactly onto the apex).  The rise to the next apex and the last
flight are the model's closed-form flow (derived here with SymPy from the model, with their
Jacobians).  The chain rule composes them over the bounces into the residual r(z) and its Jacobian
dr/dz, z = (u_1, v_1, …, u_n, v_n): in C (:func:`chain`, ``templates/c/apex_chain.c.jinja``, the
stages printed by SymPy, compiled with the model's generated C into one library, one call for all
rows), and, as the reference it is tested against, in NumPy (:func:`evaluate_numpy`).
:func:`impactgen.runtime.lockstep.lockstep_lm` (a bounded Levenberg–Marquardt run in lockstep over all
(point, start) problems) minimises Σ A_i r_i² and stops a point at its first start with E < 1e-2
under the reading's error form.  Starts (§V.A, Table 1 "Iterations 10"): 10 per point and bounce
count, u_k ~ U(−π/2, π/2) (the paper's "[0, π]" is an interval of width π; a tilt u and u + π give
the same line with the sides swapped, so the meaningful tilts are the table's upper side up,
|u| < π/2) and v_k ~ U[0, 1] (:func:`verify.paper1.disk_sim.starts`), clipped into the solver's box
|u| ≤ 1.5, −5 ≤ v ≤ 1 and, bounce by bounce, below the disk: a table drawn above the apex it must
catch is lowered to 1 cm below it (``START_CLEARANCE``).
"""

from __future__ import annotations

import csv
import ctypes
import hashlib
import math
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, Literal

import numpy as np
import sympy as sp

from derive.size import lambdify_cse
from impactgen.analysis.sweep import batch_task
from impactgen.runtime.lockstep import ACCEPTED, LMOptions, LMResult, lockstep_lm
from verify.paper1 import disk_sim

FinalState = Literal["apex", "time_T"]
ErrorForm = Literal["quartic", "quadratic"]

#: Table 1: θ_f ∈ [0, 2π] at resolution 100 and T ∈ [0.1, 1.5] at resolution 40 (grid with endpoints).
THETA_RANGE = (0.0, 2 * math.pi)
THETA_RESOLUTION = 100
T_RANGE = (0.1, 1.5)
T_RESOLUTION = 40
#: The quick grid of ``--coarse``.
COARSE_THETA_RESOLUTION = 20
COARSE_T_RESOLUTION = 8
#: §V.A: "a maximum of 5 bounces"; Table 1: "Iterations 10" random starts.
MAX_BOUNCES = 5
STARTS = 10
#: Table 1: "Error < 10^-2"; A = diag(1, 1, 50, 5) on (x, y, θ, t).
ERROR_TOL = 1e-2
WEIGHTS = np.array([1.0, 1.0, 50.0, 5.0])
START_Q = (0.0, 1.0, 0.0)
#: A start whose table k lies above the apex it must catch is lowered to this far below it.
START_CLEARANCE = 0.01
U_BOUND = disk_sim.U_BOUND
V_BOUNDS = (disk_sim.V_LOWER, disk_sim.V_UPPER)
MODEL = "bouncing_disk"
GUARD = "table"
#: The compiled bounce chain's name (``templates/c/apex_chain.c.jinja``, :func:`chain`).
CHAIN = f"{MODEL}_apex_chain"
#: 50 iterations from a damping of 1e-6 (nearly Gauss-Newton); a start whose cost decreases by less
#: than 1e-6 (relative) or whose step is below 1e-8 has converged to a point that is not a solution
#: (else accept() would have stopped it).  Chosen on 400 grid points: 100 iterations solved no more,
#: damping 1e-3 or 1e-1 solved 302 and 298 points where 1e-6 solved 313.
LM_OPTIONS = LMOptions(max_iter=50, ftol=1e-6, xtol=1e-8, lambda0=1e-6)


@dataclass(frozen=True)
class Reading:
    """How the final state and the error are read (see the module docstring)."""

    final_state: FinalState = "apex"
    error_form: ErrorForm = "quartic"

    def __post_init__(self) -> None:
        if self.final_state not in ("apex", "time_T"):
            raise ValueError(f"final_state must be 'apex' or 'time_T', not {self.final_state!r}")
        if self.error_form not in ("quartic", "quadratic"):
            raise ValueError(f"error_form must be 'quartic' or 'quadratic', not {self.error_form!r}")

    @property
    def name(self) -> str:
        return f"{self.final_state}-{self.error_form}"

    def error(self, r: np.ndarray) -> np.ndarray:
        """E per row of residuals r (k, 4)."""
        power = 4 if self.error_form == "quartic" else 2
        return np.sum(WEIGHTS * np.abs(r) ** power, axis=-1)


READINGS = {r.name: r for r in (Reading(f, e) for f in ("apex", "time_T") for e in ("quartic", "quadratic"))}
DEFAULT_READING = Reading()


def grid(coarse: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Table 1's θ_f and T values (linspace with endpoints); ``coarse``: the quick grid."""
    nt, nT = (COARSE_THETA_RESOLUTION, COARSE_T_RESOLUTION) if coarse else (THETA_RESOLUTION, T_RESOLUTION)
    return np.linspace(*THETA_RANGE, nt), np.linspace(*T_RANGE, nT)


def grid_points(coarse: bool = False) -> list[dict[str, float]]:
    """The sweep points, T-major (every θ_f at the first T, then the next T)."""
    thetas, times = grid(coarse)
    return [{"theta_f": float(th), "T": float(t)} for t in times for th in thetas]


# ----------------------------------------------------------------------- the compiled library


@cache
def _source_dir() -> Path:
    """The disk's generated directory: the committed one of a source checkout, else generated now."""
    d = Path(__file__).resolve().parents[2] / "generated" / MODEL
    if (d / f"{MODEL}.c").is_file():
        return d
    import derive
    from impactgen.runtime import codegen

    tmp = Path(tempfile.mkdtemp(prefix="impactgen-disk-")) / MODEL
    codegen.write_atomic(codegen.render(derive.load(MODEL)), tmp)
    return tmp


def _cached_library(stem: str, digest: str, make: Callable[[Path, str], None]) -> Path:
    """``lib{stem}-{digest}.so`` in a private cache directory under the temp directory (shared by
    every worker process), made once by ``make(part, tag)`` into a private part file that is then
    renamed into place (so concurrent builders never see a half-written library)."""
    from impactgen.runtime.output import atomic_path

    cache_dir = Path(tempfile.gettempdir()) / f"impactgen-{os.getuid()}"
    cache_dir.mkdir(mode=0o700, exist_ok=True)
    lib = cache_dir / f"lib{stem}-{digest}.so"
    if not lib.is_file():
        with atomic_path(lib) as part:
            make(part, part.name.split(".impactgen-tmp-", 1)[1])  # the temporary's unique pid-hex tag
    return lib


@cache
def library() -> Any:
    """The compiled generated C of the disk (a impactgen.runtime.cbuild.CLibrary), built once per C source
    (:func:`_cached_library`)."""
    from impactgen.runtime.cbuild import CLibrary, build

    src = _source_dir()
    digest = hashlib.sha256((src / f"{MODEL}.c").read_bytes()).hexdigest()[:16]

    def make(part: Path, _tag: str) -> None:
        build(src, output=part)

    return CLibrary(src, _cached_library(MODEL, digest, make))


class _BatchCalls:
    """The return map's fused batch step with its ctypes signature set up once.

    ``step(x, u_prev, u)`` evaluates, for k rows at once, the generated
    ``NAME_GUARD_poincare_step_batch`` (u_dot = 0): the map, its Jacobians in x and in
    (u_prev, u, ud), the return time and its gradient, from one flight per row.  It returns the
    five outputs and the rows whose status is IMPACTGEN_OK.
    """

    def __init__(self, lib: Any, d: int, nu: int) -> None:
        fn = getattr(lib.lib, f"{MODEL}_{GUARD}_poincare_step_batch")
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_size_t, *([ctypes.c_void_p] * 11)]
        self.fn = fn
        self.sizes = (d, d * d, d * 3 * nu, 1, d + 3 * nu)
        self.d, self.nu = d, nu

    def step(
        self, x: np.ndarray, u_prev: np.ndarray, u: np.ndarray, params: np.ndarray
    ) -> tuple[list[np.ndarray], np.ndarray]:
        k = x.shape[0]
        ins = [np.ascontiguousarray(a, dtype=float) for a in (x, u_prev, u, np.zeros((k, self.nu)), params)]
        outs = [np.empty((k, size)) for size in self.sizes]
        status = np.empty(k, dtype=np.intc)
        self.fn(k, *[a.ctypes.data for a in (*ins, *outs, status)])
        return outs, status == 0


@cache
def _calls() -> _BatchCalls:
    st = stages()
    return _BatchCalls(library(), len(st.keep), st.nu)


# ----------------------------------------------------------------------- symbolic stages


def _vectorised(args: Sequence[sp.Symbol], exprs: Sequence[sp.Expr]) -> Callable[..., np.ndarray]:
    """NumPy function of ``args`` (each an array of shape (k,)) returning (k, len(exprs)); the
    constant entries are filled once, the others evaluated by one lambdified function."""
    const = np.array([float(e) if not e.free_symbols else 0.0 for e in exprs])
    live = [j for j, e in enumerate(exprs) if e.free_symbols]
    f = sp.lambdify(list(args), [exprs[j] for j in live], modules="numpy", cse=lambdify_cse)

    def call(*vals: np.ndarray) -> np.ndarray:
        out = np.tile(const, (np.shape(vals[0])[0], 1))
        for j, v in zip(live, f(*vals), strict=True):
            out[:, j] = v
        return out

    return call


@dataclass
class _Stages:
    """The model's closed-form pieces around the generated return map (derived with SymPy)."""

    keep: list[int]  # full-state indices (q, q_dot) of the section state
    lift: Callable[..., np.ndarray]  # (section state, controls) -> [eliminated coordinate, its gradient]
    eliminate: int  # index of the eliminated coordinate in q
    virtual: Callable[..., np.ndarray]  # q -> [u_prev of a level table through q, d/dq]
    rise: Callable[..., np.ndarray]  # (q, qd) -> [apex state (q, qd), t_up; Jacobian rows]
    fly: Callable[..., np.ndarray]  # (q, qd, tau) -> [q(tau), Jacobian in (q, qd, tau)]
    h: Callable[..., Any]  # the guard h(q, u, p)
    n: int
    nu: int
    params: np.ndarray  # the model's default parameter values
    names: list[str]  # their names, in the model's order
    exprs: dict[str, tuple[list[sp.Symbol], list[sp.Expr]]]  # virtual, lift, rise, fly: (arguments, outputs)

    def values(self, params: Mapping[str, float] | None) -> np.ndarray:
        """The parameter vector: the defaults with ``params`` (name -> value) substituted."""
        p = self.params.copy()
        for name, value in (params or {}).items():
            if name not in self.names:
                raise ValueError(f"bouncing_disk has no parameter {name!r} (it has {', '.join(self.names)})")
            p[self.names.index(name)] = float(value)
        return p


@cache
def stages() -> _Stages:
    import derive
    from derive.flight import closed_form_flow
    from derive.poincare import make_section

    model = derive.load(MODEL)
    ps = list(model.parameters)  # every stage takes the parameter values last
    flow = closed_form_flow(model)
    sec = make_section(model, GUARD)
    qs, vs, us = list(model.coordinates), list(model.velocities), list(model.controls)
    n = len(qs)
    full = [*qs, *vs]
    keep = [full.index(s) for s in sec.state]
    elim = qs.index(sec.eliminate)
    others = [c for c in qs if c != sec.eliminate]  # the section state starts with them
    sol = sp.sympify(sec.solution)
    exprs: dict[str, tuple[list[sp.Symbol], list[sp.Expr]]] = {}
    exprs["lift"] = ([*others, *us, *ps], [sol, *[sp.diff(sol, w) for w in [*others, *us]]])
    # A level table through q: the tilt control 0 and the height solved from h(q, u) = 0.
    tilt, height = us
    h = model.guard(GUARD).h
    hv = sp.solve(sp.Eq(h.xreplace({tilt: 0}), 0), height)
    if len(hv) != 1:
        raise RuntimeError("the disk's guard is not solvable for the table height")
    virt = [sp.Integer(0), hv[0]]
    exprs["virtual"] = ([*qs, *ps], [*virt, *[sp.diff(e, w) for e in virt for w in qs]])
    # Rise to the apex: the vertical velocity of the flow vanishes (linear in t for the ballistic flow).
    t = flow.t
    iy = [c.name for c in qs].index("y")  # the vertical coordinate
    qd_t, q_t = flow.qd_t, flow.q_t
    t_up = sp.solve(sp.Eq(qd_t[iy], 0), t)
    if len(t_up) != 1:
        raise RuntimeError("the disk's vertical velocity does not vanish at a single time")
    apex = [*[e.xreplace({t: t_up[0]}) for e in q_t], *[e.xreplace({t: t_up[0]}) for e in qd_t], t_up[0]]
    exprs["rise"] = ([*full, *ps], [*apex, *[sp.diff(e, w) for e in apex for w in full]])
    tau = sp.Symbol("tau", real=True)
    qf = [e.xreplace({t: tau}) for e in q_t]
    exprs["fly"] = ([*full, tau, *ps], [*qf, *[sp.diff(e, w) for e in qf for w in [*full, tau]]])
    h_fn = sp.lambdify([*qs, *us, *ps], h, modules="numpy")
    return _Stages(
        keep,
        _vectorised(*exprs["lift"]),
        elim,
        _vectorised(*exprs["virtual"]),
        _vectorised(*exprs["rise"]),
        _vectorised(*exprs["fly"]),
        h_fn,
        n,
        len(us),
        np.array(model.parameter_values, dtype=float),
        [p.name for p in ps],
        exprs,
    )


def warm() -> None:
    """Derive the stages and load the compiled library now (before forking workers that inherit them)."""
    stages()
    _calls()
    chain()


# ----------------------------------------------------------------------- residuals


@dataclass
class Evaluation:
    """Residuals and Jacobians of k problems with n bounces."""

    r: np.ndarray  # (k, 4)
    J: np.ndarray  # (k, 4, 2n)
    ok: np.ndarray  # (k,) bool
    last_flight: np.ndarray  # (k,) the final flight's duration (time_T) or the last rise (apex)
    q_f: np.ndarray  # (k, n) the final configuration


def evaluate(
    z: np.ndarray, theta_f: np.ndarray, T: np.ndarray, reading: Reading, params: np.ndarray | None = None
) -> Evaluation:
    """r(z) and dr/dz for rows of z = (u_1, v_1, …, u_n, v_n), targets θ_f and T (one per row),
    by the compiled bounce chain (:func:`chain`: the generated return-map step composed in C).

    Rows whose chain leaves the model's domain (a table above the apex, a flight that never
    reaches the table, no apex after an impact) are ``ok = False`` (their r and J are NaN).
    ``params``: the model's parameter vector (default: its defaults; see :meth:`_Stages.values`).
    """
    return chain().evaluate(z, theta_f, T, reading, stages().params if params is None else params)


def evaluate_numpy(
    z: np.ndarray, theta_f: np.ndarray, T: np.ndarray, reading: Reading, params: np.ndarray | None = None
) -> Evaluation:
    """:func:`evaluate` with the chain composed in NumPy around the batch ``_poincare_step`` (the
    reference the compiled chain is tested against: same stages, an independent composition —
    reverse-mode local Jacobians here, forward-mode in C).  Its arithmetic raises no warning."""
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        return _evaluate(z, theta_f, T, reading, stages().params if params is None else params)


def chain_source() -> str:
    """The C of the bounce chain: ``templates/c/apex_chain.c.jinja`` with the model's closed-form
    stages (virtual level table, lift, rise, final flight) CSE'd and printed by SymPy, in one
    translation unit with the model's generated C (so the return-map step can be inlined)."""
    from impactgen.runtime.codegen import CPrinter, cse_block, environment

    st = stages()
    model = MODEL
    n, nu, m = st.n, st.nu, 2 * st.n

    def block(key: str, arrays: Sequence[tuple[str, int]]) -> Any:
        args, outs = st.exprs[key]
        names: dict[sp.Symbol, str] = {}
        pos = 0
        for arr, size in arrays:
            for i in range(size):
                names[args[pos]] = f"{arr}[{i}]" if arr != "tau" else "tau"
                pos += 1
        assert pos == len(args)
        return cse_block(outs, CPrinter(names), "a")

    npar = len(st.names)
    return (
        environment()
        .get_template("c/apex_chain.c.jinja")
        .render(
            name=CHAIN,
            model=model,
            guard=GUARD,
            controls=", ".join(f"u_{i}" for i in range(nu)),
            max_bounces=MAX_BOUNCES,
            n=n,
            m=m,
            m1=m + 1,
            d=len(st.keep),
            nu=nu,
            keep=st.keep,
            elim=st.eliminate,
            start=", ".join(repr(float(v)) for v in START_Q),
            start_y=repr(float(START_Q[1])),
            virtual=block("virtual", [("q", n), ("p", npar)]),
            lift=block("lift", [("xo", n - 1), ("c", nu), ("p", npar)]),
            rise=block("rise", [("s", m), ("p", npar)]),
            fly=block("fly", [("s", m), ("tau", 1), ("p", npar)]),
        )
    )


class _Chain:
    """The compiled bounce chain (``CHAIN_batch``) with its ctypes signature."""

    def __init__(self, lib: ctypes.CDLL, n: int) -> None:
        fn = getattr(lib, f"{CHAIN}_batch")
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_size_t, ctypes.c_int, ctypes.c_int, *([ctypes.c_void_p] * 9)]
        self.fn, self.lib, self.n = fn, lib, n

    def evaluate(
        self, z: np.ndarray, theta_f: np.ndarray, T: np.ndarray, reading: Reading, p: np.ndarray
    ) -> Evaluation:
        z = np.ascontiguousarray(z, dtype=float)
        k, nz = z.shape
        nb = nz // 2
        if nz != 2 * nb or nb > MAX_BOUNCES:
            raise ValueError(f"z must have 2 n columns with n <= {MAX_BOUNCES}, got {nz}")
        th = np.ascontiguousarray(np.broadcast_to(theta_f, (k,)), dtype=float)
        TT = np.ascontiguousarray(np.broadcast_to(T, (k,)), dtype=float)
        pp = np.ascontiguousarray(p, dtype=float)
        r = np.full((k, 4), np.nan)
        J = np.full((k, 4, nz), np.nan)
        last = np.full(k, np.nan)
        q_f = np.full((k, self.n), np.nan)
        ok = np.zeros(k, dtype=np.intc)
        apex = int(reading.final_state == "apex")
        arrays = (z, th, TT, pp, r, J, last, q_f, ok)
        if self.fn(k, nb, apex, *[a.ctypes.data for a in arrays]) != 0:
            raise ValueError(f"the chain refused {nb} bounces")
        good = ok.astype(bool)
        r[~good] = np.nan
        J[~good] = np.nan
        return Evaluation(r, J, good, last, q_f)


@cache
def chain() -> _Chain:
    """The bounce chain compiled once per source (:func:`_cached_library`)."""
    from impactgen.runtime.cbuild import compile_source

    src = _source_dir()
    text = f'#include "{MODEL}.c"\n' + chain_source()
    digest = hashlib.sha256((src / f"{MODEL}.c").read_bytes() + text.encode()).hexdigest()[:16]

    def make(part: Path, tag: str) -> None:
        c_file = part.parent / f".{CHAIN}-{digest}.{tag}.c"
        c_file.write_text(text)
        try:
            compile_source(c_file, part, ("-O2", f"-I{src}"))
        finally:
            c_file.unlink(missing_ok=True)

    return _Chain(ctypes.CDLL(str(_cached_library(CHAIN, digest, make))), stages().n)


def _evaluate(z: np.ndarray, theta_f: np.ndarray, T: np.ndarray, reading: Reading, p: np.ndarray) -> Evaluation:
    """The chain forward over the bounces, keeping each stage's local Jacobian, then dr/dz by one
    reverse sweep (the 4-row adjoint): no array carries the z dimension through the bounces.

    The chain's state is s = (q, q_dot, t) (2n + 1): the apex state a_b and its time before
    bounce b, the post-impact state and the impact time after it.  A bounce's local Jacobians are
    D = ds_post/ds_apex and C = ds_post/dc_b (c_b = (u_b, v_b)); a rise's is ds_apex/ds_post."""
    st = stages()
    z = np.asarray(z, dtype=float)
    k, nz = z.shape
    nb = nz // 2
    n, nu = st.n, st.nu
    m = 2 * n
    keep, elim = st.keep, st.eliminate
    d = len(keep)
    calls = _calls()
    a = np.zeros((k, m))
    a[:, :n] = START_Q
    t_a = np.zeros(k)
    ok = np.ones(k, dtype=bool)
    post, t_hit = a, t_a
    links: list[tuple[np.ndarray, np.ndarray | None, int]] = []  # (D, C or None, bounce)
    for b in range(nb):
        c = z[:, 2 * b : 2 * b + 2]
        vr = st.virtual(*a[:, :n].T, *p)  # the level table through the apex, and its derivative in q
        u_prev = vr[:, :nu]
        (x_out, jx, ju, tau, g), good = calls.step(a[:, keep], u_prev, c, p)
        ok &= good
        # G: d(x_out, tau)/d(x_in, u_prev, u) as one (d + 1) x (d + 3 nu) block per row.
        G = np.concatenate([np.concatenate([jx.reshape(k, d, d), ju.reshape(k, d, 3 * nu)], axis=2), g[:, None, :]], 1)
        Xa = np.zeros((k, d + 1, m))  # d(x_out, tau)/d a
        Xa[:, :, keep] = G[:, :, :d]
        Xa[:, :, :n] += G[:, :, d : d + nu] @ vr[:, nu:].reshape(k, nu, n)
        Xc = G[:, :, d + nu : d + 2 * nu]  # d(x_out, tau)/dc
        # Lift onto table c: the eliminated coordinate from the other coordinates and c.
        lf = st.lift(*x_out[:, : n - 1].T, *c.T, *p)
        post = np.zeros((k, m))
        post[:, keep] = x_out
        post[:, elim] = lf[:, 0]
        t_hit = t_a + tau[:, 0]
        D = np.zeros((k, m + 1, m + 1))
        C = np.zeros((k, m + 1, nu))
        D[:, keep, :m] = Xa[:, :d]
        D[:, m, :m] = Xa[:, d]
        D[:, m, m] = 1.0
        D[:, elim, :m] = (lf[:, None, 1:n] @ Xa[:, : n - 1])[:, 0]
        C[:, keep] = Xc[:, :d]
        C[:, m] = Xc[:, d]
        C[:, elim] = (lf[:, None, 1:n] @ Xc[:, : n - 1])[:, 0] + lf[:, n:]
        links.append((D, C, b))
        if b < nb - 1 or reading.final_state == "apex":
            out = st.rise(*post.T, *p)  # apex state, rise time; their Jacobian in the post state
            a, up = out[:, :m], out[:, m]
            R = np.zeros((k, m + 1, m + 1))
            R[:, :, :m] = out[:, m + 1 :].reshape(k, m + 1, m)
            R[:, m, m] = 1.0
            t_a = t_hit + up
            ok &= up > 0
            links.append((R, None, b))
    W = np.zeros((k, 4, m + 1))  # dr / ds at the chain's end
    if reading.final_state == "apex":
        q_f, t_f = a[:, :n], t_a
        last = t_a - t_hit if nb else np.zeros(k)
        W[:, 0, 0] = W[:, 1, 1] = W[:, 2, 2] = 1.0
        W[:, 3, m] = 1.0
    else:
        tau_f = T - t_hit
        out = st.fly(*post.T, tau_f, *p)
        q_f, t_f = out[:, :n], T
        jf = out[:, n:].reshape(k, n, m + 1)
        W[:, :3, :m] = jf[:, :3, :m]
        W[:, :3, m] = -jf[:, :3, m]
        last = tau_f
    r = np.stack([q_f[:, 0], q_f[:, 1] - START_Q[1], q_f[:, 2] - theta_f, t_f - T], axis=1)
    J = np.zeros((k, 4, nz))
    for i in range(len(links) - 1, -1, -1):
        D, C_b, b = links[i]
        if C_b is not None:
            J[:, :, 2 * b : 2 * b + 2] = W @ C_b
        if i:
            W = W @ D
    if reading.final_state == "time_T":
        r[:, 3] = 0.0
    bad = ~ok | ~np.all(np.isfinite(r), axis=1) | ~np.all(np.isfinite(J), axis=(1, 2))
    return Evaluation(r, J, ~bad, last, q_f)


# ----------------------------------------------------------------------- starts and solving


def start_seed(seed: int, n: int) -> int:
    """The seed of a point's starts for n bounces (independent streams per bounce count)."""
    return int(np.random.SeedSequence(seed, spawn_key=(n,)).generate_state(1, np.uint64)[0])


def repaired_starts(raw: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Clip raw starts (k, 2n) into the box and, bounce by bounce, lower each table that lies above
    the apex it must catch to ``START_CLEARANCE`` below it."""
    z = np.array(raw, dtype=float)
    k, nz = z.shape
    z[:, 0::2] = np.clip(z[:, 0::2], -U_BOUND, U_BOUND)
    z[:, 1::2] = np.clip(z[:, 1::2], *V_BOUNDS)
    st = stages()
    for b in range(nz // 2):
        # The apex where bounce b starts: the chain of the first b bounces (apex reading of them).
        if b == 0:
            apex = np.tile(START_Q, (k, 1))
        else:
            apex = _apex_after(z[:, : 2 * b], p)
        u, v = z[:, 2 * b], z[:, 2 * b + 1]
        # h is affine in v with slope 1: the highest table below the apex is v* = v - h(apex; u, v).
        hv = np.broadcast_to(np.asarray(st.h(*apex.T, u, v, *p), dtype=float), u.shape)
        v_max = v - hv - START_CLEARANCE
        z[:, 2 * b + 1] = np.where(np.isfinite(v_max), np.minimum(v, v_max), v)
    return z


def _apex_after(z: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The configuration at the apex after the bounces z (rows with a broken chain: NaN): the
    apex reading's final state of :func:`evaluate`."""
    k = z.shape[0]
    ev = evaluate(z, np.zeros(k), np.zeros(k), Reading("apex"), p)
    q = ev.q_f.copy()
    q[~ev.ok] = np.nan
    return q


@dataclass
class PointResult:
    """One grid point's answer (a row of paper1_fig3.csv)."""

    theta_f: float
    T: float
    bounces: int  # -1: no solution with at most MAX_BOUNCES bounces
    E: float | None  # the error of the reported solution (or of the best attempt when none)
    controls: list[float] = field(default_factory=list)  # u_1, v_1, …, u_n, v_n
    start: int | None = None  # index of the start (0..9) that found it
    iterations: int = 0  # LM iterations of the successful start

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def solve_points(
    points: Sequence[Mapping[str, Any]],
    seeds: Sequence[int],
    reading: Reading = DEFAULT_READING,
    *,
    max_bounces: int = MAX_BOUNCES,
    n_starts: int = STARTS,
    options: LMOptions = LM_OPTIONS,
    params: Mapping[str, float] | None = None,
) -> list[PointResult]:
    """The least bounce count of every point, all points' starts solved in lockstep per bounce count.

    ``params``: model parameters other than the defaults (name -> value, e.g. ``{"R": 0.05}``)."""
    p = stages().values(params)
    theta = np.array([p["theta_f"] for p in points], dtype=float)
    T = np.array([p["T"] for p in points], dtype=float)
    P = len(points)
    results: list[PointResult | None] = [None] * P
    best_e = np.full(P, np.inf)
    # Zero bounces: the start itself (apex) or a free fall for T (time_T).
    ev0 = evaluate(np.zeros((P, 0)), theta, T, reading, p)
    e0 = reading.error(ev0.r)
    for i in range(P):
        best_e[i] = e0[i]
        if ev0.ok[i] and e0[i] < ERROR_TOL and (reading.final_state == "apex" or ev0.last_flight[i] >= 0):
            results[i] = PointResult(float(theta[i]), float(T[i]), 0, float(e0[i]))
    for nb in range(1, max_bounces + 1):
        todo = np.array([i for i in range(P) if results[i] is None], dtype=int)
        if not todo.size:
            break
        raw = np.concatenate([disk_sim.starts(start_seed(int(seeds[i]), nb), nb, n_starts) for i in todo])
        rows = np.repeat(todo, n_starts)
        z0 = repaired_starts(raw, p)
        lo = np.tile([-U_BOUND, V_BOUNDS[0]], nb)
        hi = np.tile([U_BOUND, V_BOUNDS[1]], nb)
        res = _solve(z0, lo, hi, rows, options, reading, theta, T, p)
        e = reading.error(res.residual / np.sqrt(WEIGHTS)) if res.residual.size else np.full(len(rows), np.inf)
        for j in range(len(rows)):
            i = int(rows[j])
            if np.isfinite(e[j]) and e[j] < best_e[i]:
                best_e[i] = e[j]
            if res.status[j] == ACCEPTED and results[i] is None:
                results[i] = PointResult(
                    float(theta[i]),
                    float(T[i]),
                    nb,
                    float(e[j]),
                    [float(v) for v in res.x[j]],
                    int(j - np.searchsorted(rows, i)),
                    int(res.iterations[j]),
                )
    out = []
    for i in range(P):
        r = results[i]
        if r is None:
            r = PointResult(float(theta[i]), float(T[i]), -1, float(best_e[i]) if np.isfinite(best_e[i]) else None)
        out.append(r)
    return out


def _solve(
    z0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    rows: np.ndarray,
    options: LMOptions,
    reading: Reading,
    theta: np.ndarray,
    T: np.ndarray,
    p: np.ndarray,
) -> LMResult:
    """Lockstep LM over the (point, start) problems ``rows`` on the weighted residuals sqrt(A) r."""
    sq = np.sqrt(WEIGHTS)
    # The last flight's duration at each problem's latest evaluated point: accept() sees only the
    # accepted points, whose latest evaluation is that point.
    last = np.full(len(rows), np.nan)

    def fun(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ev = evaluate(x, theta[rows[idx]], T[rows[idx]], reading, p)
        last[idx] = ev.last_flight
        return ev.r * sq, ev.J * sq[None, :, None], ev.ok

    def accept(rw: np.ndarray, idx: np.ndarray) -> np.ndarray:
        good = reading.error(rw / sq) < ERROR_TOL
        if reading.final_state == "time_T":
            good &= last[idx] >= 0  # the last impact before T
        return good

    return lockstep_lm(fun, z0, lo, hi, accept=accept, groups=rows, options=options)


def disk_params(params: Mapping[str, float] | None) -> disk_sim.DiskParams:
    """The independent simulator's parameters for the model parameters ``params`` (defaults else)."""
    st = stages()
    return disk_sim.DiskParams(**dict(zip(st.names, (float(v) for v in st.values(params)), strict=True)))


def check_solution(r: PointResult, reading: Reading, params: Mapping[str, float] | None = None) -> tuple[float, bool]:
    """The independent re-simulation of a reported solution: :func:`verify.paper1.disk_sim.simulate_ode`
    (hand-written physics, flights by solve_ivp with event location; no generated code), its error
    under the reading's form and whether it confirms the solution (E < 1e-2, feasible, and in
    "time_T" the last impact before T)."""
    sim = disk_sim.simulate_ode(np.array(r.controls), r.theta_f, r.T, reading.final_state, disk_params(params))
    e = float(sim.E(reading.error_form))
    return e, bool(sim.accepted_physics and e < ERROR_TOL)


@batch_task
def fig3_chunk(points: list[dict[str, Any]], seeds: list[int]) -> list[dict[str, Any]]:
    """The sweep's batched task: solve a chunk of grid points in lockstep.  Every point carries
    the reading (``final_state``, ``error_form``) and ``check``: ``"ode"`` re-simulates each
    solution with :func:`check_solution`, ``"none"`` does not (benchmarks).  A point that carries
    its grid ``index`` and the map's ``seed`` draws its starts from those
    (``point_seed(seed, index)``) instead of the sweep's per-point seed, so that the results do not
    depend on the order in which the sweep visits the grid."""
    if not points:
        return []
    from impactgen.analysis.sweep import point_seed

    seeds = [
        point_seed(int(p["seed"]), int(p["index"])) if "index" in p else s for p, s in zip(points, seeds, strict=True)
    ]
    reading = Reading(points[0]["final_state"], points[0]["error_form"])
    params = points[0].get("params") or None
    if any(
        Reading(p["final_state"], p["error_form"]) != reading or (p.get("params") or None) != params for p in points
    ):
        raise ValueError("a chunk mixes readings or parameters")
    out = []
    for r, p in zip(solve_points(points, seeds, reading, params=params), points, strict=True):
        row = r.to_json()
        if p.get("check") == "ode" and r.bounces > 0:
            row["E_check"], row["confirmed"] = check_solution(r, reading, params)
        elif r.bounces == 0:
            # no control to re-simulate: the zero-bounce error in closed form by the other simulator
            sim = disk_sim.simulate(np.zeros(0), r.theta_f, r.T, reading.final_state, disk_params(params))
            row["E_check"] = float(sim.E(reading.error_form))
            row["confirmed"] = bool(row["E_check"] < ERROR_TOL)
        out.append(row)
    return out


# ----------------------------------------------------------------------- the three features of §V.A


def one_bounce_drift(params: Mapping[str, float] | None = None) -> dict[str, float]:
    """Why one bounce reaches only small angles: the disk falls from rest at x = 0 and meets the
    table at x = 0; after the impact x and θ grow linearly in time, so x_f / θ_f = ẋ⁺ / θ̇⁺, which
    depends on the tilt u alone (the fall speed scales both).  Computed with the independent
    rolling law (:func:`verify.paper1.disk_sim.rolling_reset`) over the tilts whose rebound rises (ẏ⁺ > 0,
    else there is no apex): the least |x_f / θ_f| and, with |x_f| below the reading's bound, the
    largest θ_f one bounce can reach."""
    us = np.linspace(1e-3, U_BOUND, 3000)
    dp = disk_params(params)
    ratio, rises = [], []
    for u in us:
        qd = disk_sim.rolling_reset(np.array(START_Q), np.array([0.0, -1.0, 0.0]), float(u), dp)
        ratio.append(abs(qd[0] / qd[2]))
        rises.append(qd[1] > 0)
    r = np.array(ratio)[np.array(rises)]
    u_ok = us[np.array(rises)]
    return {"min_ratio": float(r.min()), "at_tilt": float(u_ok[np.argmin(r)]), "max_rising_tilt": float(u_ok.max())}


def features(
    rows: Sequence[Mapping[str, Any]], reading: Reading, params: Mapping[str, float] | None = None
) -> dict[str, Any]:
    """Numbers for §V.A's three features on a computed map (rows in grid order, T-major)."""
    thetas = sorted({float(r["theta_f"]) for r in rows})
    times = sorted({float(r["T"]) for r in rows})
    nt = len(thetas)
    b = np.array([int(r["bounces"]) for r in rows]).reshape(len(times), nt)
    th = np.array(thetas)
    # (i) the zero-bounce wedge, and the closed form of the other simulator
    zero = np.argwhere(b == 0)
    predicted = 0
    for r in rows:
        sim = disk_sim.simulate(
            np.zeros(0), float(r["theta_f"]), float(r["T"]), reading.final_state, disk_params(params)
        )
        predicted += bool(sim.E(reading.error_form) < ERROR_TOL)
    # (ii) the asymmetry: theta_f against its mirror 2 pi - theta_f (the grid is symmetric)
    mirror = b[:, ::-1]
    low, high = th < math.pi, th > math.pi
    # (iii) the spiral: where one bounce suffices, and the 2-bounce points at large angles and short times
    one = np.argwhere(b == 1)
    two = np.argwhere(b == 2)
    drift = one_bounce_drift(params)
    power = 4 if reading.error_form == "quartic" else 2
    x_bound = ERROR_TOL ** (1 / power)  # |x_f| alone may not exceed this
    t_arr = np.array(times)
    t_min_one = [float(t_arr[b[:, j] == 1].min()) if np.any(b[:, j] == 1) else None for j in range(nt)]
    return {
        "zero_bounce": {
            "points": len(zero),
            "predicted_by_disk_sim": int(predicted),
            "max_theta_f": float(th[zero[:, 1]].max()) if len(zero) else None,
            "max_T": float(t_arr[zero[:, 0]].max()) if len(zero) else None,
        },
        "asymmetry": {
            "mirror_pairs_differing": int(np.sum(b[:, : nt // 2] != mirror[:, : nt // 2])),
            "mirror_pairs": int(b[:, : nt // 2].size),
            "failures_theta_below_pi": int(np.sum(b[:, low] < 0)),
            "failures_theta_above_pi": int(np.sum(b[:, high] < 0)),
            "zero_bounce_theta_above_pi": int(np.sum(b[:, high] == 0)),
        },
        "spiral": {
            "one_bounce_points": len(one),
            "one_bounce_max_theta_f": float(th[one[:, 1]].max()) if len(one) else None,
            "two_bounce_points": len(two),
            "two_bounce_beyond_one_bounce_reach": int(
                np.sum(th[two[:, 1]] > (th[one[:, 1]].max() if len(one) else -1.0))
            ),
            "least_T_of_one_bounce_by_theta_f": t_min_one,
            "drift_ratio_min": drift["min_ratio"],
            "drift_ratio_at_tilt": drift["at_tilt"],
            "max_rising_tilt": drift["max_rising_tilt"],
            "x_bound": x_bound,
            "one_bounce_theta_bound": x_bound / drift["min_ratio"],
        },
    }


def read_fig3_csv(path: Path) -> list[dict[str, Any]]:
    """The rows of a paper1_fig3.csv (controls as a list, missing values as None)."""
    rows = []
    with open(path, newline="") as f:
        for rec in csv.DictReader(f):
            controls = []
            for k in range(1, 6):
                if rec.get(f"u_{k}"):
                    controls += [float(rec[f"u_{k}"]), float(rec[f"v_{k}"])]
            rows.append(
                {
                    "theta_f": float(rec["theta_f"]),
                    "T": float(rec["T"]),
                    "bounces": int(rec["bounces"]),
                    "E": float(rec["E"]) if rec["E"] else None,
                    "controls": controls,
                    "start": int(rec["start"]) if rec["start"] else None,
                    "E_check": float(rec["E_check"]) if rec["E_check"] else None,
                }
            )
    return rows
