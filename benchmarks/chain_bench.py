"""Benchmark: the n-link chain against a wall, derived, emitted and compiled (issue 15, section 1).

For n = 2 … N (default 10), on the model file a user writes (:func:`derive.zoo.chain_wall_toml`),
in one process and one run, side by side:

* impactgen's stages: ``load`` (parse, validate, mass matrix, potential, forcing), ``specs`` (the
  reset law, flights and every function spec), ``render`` (CSE and printing of C and CasADi),
  ``compile`` (the generated C at -O2 with the strict flags);
* SymPy's ``LagrangesMethod`` forming the same chain's mass matrix and forcing alone (the chain
  built with ``dynamicsymbols``, the same Lagrangian);
* the reset's size: operations of q_dot^+ with each distinct subexpression once, and after SymPy's
  CSE (what the C computes);
* the compiled reset's time per call: ``NAME_wall_reset_batch`` over 100,000 approaching states on
  the wall (best of 5 passes);
* the mass matrix: M as impactgen forms it (:func:`derive.mechanics.natural_split`: from the
  Jacobians of the velocity components, each entry tidied) against SymPy's Hessian of L
  (``sympy.hessian``), seconds with SymPy's cache cleared and operations each distinct
  subexpression once.

Writes the "n-link chain" section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import ctypes
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp
import sympy.physics.mechanics as me

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT))
from reset_size import write_section  # noqa: E402

import derive  # noqa: E402
import derive.linsolve  # noqa: E402
from derive.impact import derive_reset  # noqa: E402
from derive.mechanics import natural_split  # noqa: E402
from derive.size import dag_ops  # noqa: E402
from derive.zoo import chain_wall_toml  # noqa: E402
from impactgen.runtime import codegen  # noqa: E402
from impactgen.runtime.cbuild import build  # noqa: E402
from impactgen.runtime.machine import machine  # noqa: E402
from verify.reference import sample_impacts  # noqa: E402

HEADING = "## n-link chain against a wall (issue 15)"
#: Up to this n the bench also derives the reset in closed form (symbolic LU) to compare sizes.
CLOSED_FORM_MAX_N = 6
STATES = 100_000


def lagranges_method(n: int) -> float:
    """Seconds for sympy.physics.mechanics.LagrangesMethod to form M and the forcing of the chain."""
    t0 = time.perf_counter()
    q = me.dynamicsymbols(f"q1:{n + 1}")
    qd = [me.dynamicsymbols(f"q{i + 1}", 1) for i in range(n)]
    m, length, g = sp.symbols("m l g")
    kinetic = sp.Integer(0)
    vx = vy = sp.Integer(0)
    for k in range(n):
        vx += length * sp.cos(q[k]) * qd[k]
        vy += length * sp.sin(q[k]) * qd[k]
        kinetic += m / 2 * (vx**2 + vy**2)
    potential = -m * g * length * sum((n - j) * sp.cos(q[j]) for j in range(n))
    lm = me.LagrangesMethod(kinetic - potential, q)
    lm.form_lagranges_equations()
    _ = lm.mass_matrix, lm.forcing
    return time.perf_counter() - t0


def reset_ns(lib_path: Path, model: derive.ImpactModel) -> float:
    """ns per call of the compiled reset on approaching states on the wall (best of 5 passes)."""
    lib = ctypes.CDLL(str(lib_path))
    fn = getattr(lib, f"{model.name}_wall_reset_batch")
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_size_t, *([ctypes.c_void_p] * 7)]
    base = sample_impacts(model, "wall", 200, seed=1)
    idx = np.arange(STATES) % len(base)
    q = np.ascontiguousarray([base[i][0] for i in idx])
    v = np.ascontiguousarray([base[i][1] for i in idx])
    n = q.shape[1]
    p = np.ascontiguousarray(model.parameter_values, dtype=float)
    out = np.empty((STATES, n))
    status = np.empty(STATES, dtype=np.intc)
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        fn(STATES, q.ctypes.data, v.ctypes.data, None, None, p.ctypes.data, out.ctypes.data, status.ctypes.data)
        best = min(best, time.perf_counter() - t0)
    if not (status == 0).all():
        raise RuntimeError(f"{model.name}: the reset refused {(status != 0).sum()} sampled states")
    return best / STATES * 1e9


def mass_matrix_columns(model: derive.ImpactModel) -> dict[str, float]:
    """natural_split's M against sympy.hessian of L: seconds (cache cleared) and operations."""
    sp.core.cache.clear_cache()
    t0 = time.perf_counter()
    mass = natural_split(model.lagrangian, model.velocities)[0]
    t_ours = time.perf_counter() - t0
    sp.core.cache.clear_cache()
    t0 = time.perf_counter()
    hess = sp.hessian(model.lagrangian, model.velocities)
    t_hess = time.perf_counter() - t0
    return {"m_s": t_ours, "m_ops": dag_ops(list(mass)), "hess_s": t_hess, "hess_ops": dag_ops(list(hess))}


def chain_row(n: int, with_lm: bool, definitions: bool = False) -> dict[str, Any]:
    text = chain_wall_toml(n, definitions)
    t0 = time.perf_counter()
    model = derive.loads(text, source=f"chain{n}_wall.toml")
    t_load = time.perf_counter() - t0
    # render() derives the specs itself; they are timed inside it, and derived once (a second
    # derivation runs against SymPy's cache full of the first one's expressions, which is slower).
    spent: list[float] = []
    specs_holder: list[list] = []
    original = codegen.emitted_specs

    def timed_specs(m: derive.ImpactModel) -> list:
        t = time.perf_counter()
        out = original(m)
        spent.append(time.perf_counter() - t)
        specs_holder.append(out)
        return out

    codegen.emitted_specs = timed_specs  # type: ignore[assignment]
    try:
        t0 = time.perf_counter()
        files = codegen.render(model)
        t_all = time.perf_counter() - t0
    finally:
        codegen.emitted_specs = original
    t_specs, t_render = spent[0], t_all - spent[0]
    reset = next(sp_ for sp_ in specs_holder[0] if sp_.name == f"{model.name}_wall_reset")
    qd_plus = list(reset.outputs[0].exprs)
    # With a runtime solve (derive/linsolve.py) the C also forms the solve's M and right-hand side.
    solved = [e for s in reset.solves for e in (*s.matrix, *s.rhs)]
    reps, reduced = sp.cse([*solved, *qd_plus], order="none")
    closed_ops = closed_ns = float("nan")
    if reset.solves and n <= CLOSED_FORM_MAX_N:
        # the same law in closed form (symbolic LU), its size and its compiled reset, for comparison
        saved = derive.linsolve.RUNTIME_SOLVE_MIN_N
        derive.linsolve.RUNTIME_SOLVE_MIN_N = n + 1
        try:
            closed_ops = derive_reset(model, "wall").op_count()
            closed_files = codegen.render(model)
        finally:
            derive.linsolve.RUNTIME_SOLVE_MIN_N = saved
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / model.name
            codegen.write_atomic(closed_files, out)
            closed_ns = reset_ns(build(out), model)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / model.name
        codegen.write_atomic(files, out)
        t0 = time.perf_counter()
        lib = build(out)
        t_compile = time.perf_counter() - t0
        ns = reset_ns(lib, model)
    return {
        "n": n,
        "definitions": int(definitions),
        "chars": len(text),
        "load": t_load,
        "specs": t_specs,
        "render": t_render,
        "compile": t_compile,
        "total": t_load + t_specs + t_render + t_compile,
        "reset_ops": dag_ops([*solved, *qd_plus]),
        "solve": f"{reset.solves[0].n} x {reset.solves[0].k}" if reset.solves else "—",
        "closed_ops": closed_ops,
        "closed_ns": closed_ns,
        "reset_cse_ops": dag_ops([*(e for _, e in reps), *reduced]),
        "reset_ns": ns,
        "lm": lagranges_method(n) if with_lm else float("nan"),
        **mass_matrix_columns(model),
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=10, help="largest chain (default 10)")
    ap.add_argument("--lm-max-n", type=int, default=10, help="largest chain for LagrangesMethod (default 10)")
    ap.add_argument(
        "--definitions-n",
        default="10,12,15,20",
        help="chains written with a [definitions] table (comma-separated n; default 10,12,15,20)",
    )
    ap.add_argument("--no-write", action="store_true", help="print only; do not update docs/benchmarks.md")
    args = ap.parse_args(argv)
    rows = []
    plan = [(n, False) for n in range(2, args.max_n + 1)]
    plan += [(int(n), True) for n in args.definitions_n.split(",") if n.strip()]
    for n, with_defs in plan:
        rows.append(chain_row(n, n <= args.lm_max_n, with_defs))
        r = rows[-1]
        print(
            f"n={n}{' (definitions)' if with_defs else ''}: load {r['load']:.2f} s, specs {r['specs']:.2f} s, render {r['render']:.2f} s, "
            f"compile {r['compile']:.2f} s, total {r['total']:.2f} s; LagrangesMethod {r['lm']:.2f} s; "
            f"reset {r['reset_ops']} ops ({r['reset_cse_ops']} after CSE), {r['reset_ns']:.0f} ns/call; "
            f"M {r['m_s']:.2f} s {r['m_ops']} ops, hessian {r['hess_s']:.2f} s {r['hess_ops']} ops",
            flush=True,
        )
    by_n = {int(r["n"]): r for r in rows if not r["definitions"]}
    by_n_defs = {int(r["n"]): r for r in rows if r["definitions"]}
    lines = [
        HEADING,
        "",
        f"Command: `make bench  (python benchmarks/chain_bench.py)`. Machine: {machine()}.",
        "",
        "The model file a user writes for an n-link planar chain whose tip strikes a wall (`derive.zoo."
        "chain_wall_toml`; n = 5 is `tests/models/chain5_wall.toml`), through impactgen's stages in one process "
        "(imports excluded): `load` (parse, validate, mass matrix, potential, forcing), `specs` (reset law, flights, "
        "every function spec), `render` (CSE and printing of C and CasADi), `compile` (the C at -O2, strict "
        "flags); beside it, SymPy's `LagrangesMethod` forming the same chain's mass matrix and forcing alone. "
        "Reset size: operations of q_dot^+ (and, where the reset solves M X = dh^T at run time, of M(q) and dh, "
        "`derive/linsolve.py`; column *solve*: the size of X) with each distinct subexpression once, and after "
        "SymPy's CSE (what the C computes, besides the n x n Cholesky factorisation and substitution); *closed form*: "
        f"the operations of the same law with the symbolic LU solve it replaced, and its compiled reset's time "
        f"(n <= {CLOSED_FORM_MAX_N}, built in the same run); reset time: the compiled `_wall_reset_batch` over {STATES:,} approaching states, best of 5, "
        "ns per state.",
        "",
        "The rows marked *defs* are the same chain written with a `[definitions]` table of the joints' positions "
        "and velocities (`chain_wall_toml(n, definitions=True)`; from n = 15 on the Lagrangian written out does not "
        "fit the 4,000-character cap of one expression string).",
        "",
        "Last two columns: the mass matrix as impactgen's loader forms it (`derive.mechanics.natural_split`: "
        "M = sum_k 2 c_k J_k^T J_k from the Jacobians of the velocity components, each entry tidied once by "
        "`tidy_mass_entry`) against SymPy's Hessian of the same Lagrangian (`sympy.hessian`), each timed once "
        "after `sympy.core.cache.clear_cache()`; operations with each distinct subexpression once.",
        "",
        "| n | file chars | load | specs | render | compile | impactgen total | LagrangesMethod | ratio | "
        "solve | reset ops | after CSE | closed form | reset ns/call | closed form ns/call | "
        "M: impactgen | M: sympy.hessian |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lm = f"{r['lm']:.2f} s" if r["lm"] == r["lm"] else "—"
        ratio = f"{r['lm'] / r['total']:.1f}x" if r["lm"] == r["lm"] else "—"
        closed = f"{int(r['closed_ops']):,}" if r["closed_ops"] == r["closed_ops"] else "—"
        closed_t = f"{r['closed_ns']:.0f}" if r["closed_ns"] == r["closed_ns"] else "—"
        lines.append(
            f"| {r['n']}{' defs' if r['definitions'] else ''} | {r['chars']:,} | {r['load']:.2f} s | {r['specs']:.2f} s | {r['render']:.2f} s | "
            f"{r['compile']:.2f} s | {r['total']:.2f} s | {lm} | {ratio} | {r['solve']} | {r['reset_ops']:,} | "
            f"{r['reset_cse_ops']:,} | {closed} | {r['reset_ns']:.0f} | {closed_t} | "
            f"{r['m_s']:.2f} s, {r['m_ops']:,} ops | {r['hess_s']:.2f} s, {r['hess_ops']:,} ops |"
        )
    lines.append("")
    verdicts = []
    if 7 in by_n and by_n[7]["lm"] == by_n[7]["lm"]:
        ratio7 = by_n[7]["lm"] / by_n[7]["total"]
        verdicts.append(
            f"at n = 7 impactgen's pipeline is {ratio7:.1f}x faster than LagrangesMethod alone (target 10x: "
            f"{'met' if ratio7 >= 10 else 'not met'})"
        )
    if 10 in by_n:
        t10, ns10 = by_n[10]["total"], by_n[10]["reset_ns"]
        verdicts.append(f"n = 10 takes {t10:.1f} s end to end (target 10 s: {'met' if t10 <= 10 else 'not met'})")
        verdicts.append(
            f"the 10-link reset runs in {ns10:.0f} ns per call (target 1 µs: {'met' if ns10 < 1000 else 'not met'})"
        )
    if 20 in by_n_defs:
        t20 = by_n_defs[20]["total"]
        verdicts.append(f"n = 20 (definitions) takes {t20:.1f} s (target 60 s: {'met' if t20 <= 60 else 'not met'})")
    if verdicts:
        lines += ["Issue 15's targets in this run: " + "; ".join(verdicts) + ".", ""]
    text = "\n".join(lines)
    if not args.no_write:
        write_section(ROOT / "docs" / "benchmarks.md", HEADING, text)
        print("updated docs/benchmarks.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
