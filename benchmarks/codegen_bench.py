"""Benchmark: generated C against hand-written C and against a naive CasADi transcription.

Measured side by side in one run, one executable, the same flags (-O3 -march=native):

* ``generated``: generated/bouncing_disk/bouncing_disk.c, ``bouncing_disk_table_reset``;
* ``handwritten``: benchmarks/c/handwritten_disk_reset.c, the same law written by hand;
* ``casadi-naive``: CasADi's CodeGenerator output for the same law transcribed directly
  from the derivation, as a first attempt would write it: symbolic M^-1 (``ca.inv``),
  the projection matrix, the Gram inverse and the quadratic formula.

The batch is 10^6 random approaching states (generated once, shared), timed as the
best of 7 passes.  Then, for every emitted function of every built-in model: ns per
call on random inputs in [-1, 1] (256 inputs cycled 200 times, so they stay in cache; with
the fraction of calls that return OK, since early exits are part of the mix), its operation count, and the compile time of each
generated file at -O2.  Writes the "Generated C" section of docs/benchmarks.md.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from reset_size import write_section  # noqa: E402

from impactgen.runtime.machine import machine  # noqa: E402

FLAGS = ["-O3", "-march=native"]
N_STATES = 1_000_000
PASSES = 7


def naive_casadi_reset() -> ca.Function:
    """The disk's constrained reset transcribed naively into CasADi SX."""
    q, v, u, ud, p = (ca.SX.sym(n, k) for n, k in (("q", 3), ("qd_minus", 3), ("u", 2), ("ud", 2), ("p", 4)))
    m, r, inertia = p[0], p[1], p[2]
    mass = ca.diag(ca.vertcat(m, m, inertia))
    minv = ca.inv(mass)
    a = ca.horzcat(ca.sin(u[0]), -ca.cos(u[0]), 0)
    h_u = ca.horzcat(q[0] * ca.cos(u[0]) + q[1] * ca.sin(u[0]), 1)
    b = ca.mtimes(h_u, ud)
    cons = ca.horzcat(ca.cos(u[0]), ca.sin(u[0]), r)
    grad = ca.mtimes(minv, a.T)
    gamma = ca.mtimes(a, grad)
    proj = ca.SX.eye(3) - ca.mtimes(grad, a) / gamma
    cg = ca.mtimes(cons, proj)
    gram = ca.mtimes(ca.mtimes(cg, minv), cg.T)
    lam = -ca.mtimes(ca.inv(gram), ca.mtimes(cg, v))
    w = v + ca.mtimes(ca.mtimes(minv, cg.T), lam)
    sigma = ca.mtimes(a, v) + b
    q_energy = ca.mtimes(ca.mtimes(lam.T, gram), lam)
    qa, qb, qc = gamma / 2, sigma, -q_energy / 2
    eps = (-qb - ca.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    out = w + eps * grad
    return ca.Function("naive_reset", [q, v, u, ud, p], [out])


DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "bouncing_disk.h"
#include "naive_reset.h"
int handwritten_disk_reset(const double *q, const double *v, const double *u, const double *ud, const double *p, double *out);
static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }
int main(void) {
    const long n = %(n)d;
    double *q = malloc(sizeof(double) * 3 * n), *v = malloc(sizeof(double) * 3 * n);
    double *u = malloc(sizeof(double) * 2 * n), *ud = malloc(sizeof(double) * 2 * n);
    double *out = malloc(sizeof(double) * 3 * n);
    const double p[4] = {1.0, 0.1, 0.005, 9.81};
    double best[3] = {1e30, 1e30, 1e30}, check = 0.0, maxdiff[2] = {0.0, 0.0};
    long i; int pass, k, bad = 0;
    casadi_int iw[64]; casadi_real w[4096];
    srand(1);
    for (i = 0; i < n; ++i) {
        double *qi = q + 3 * i, *vi = v + 3 * i, *ui = u + 2 * i, *udi = ud + 2 * i;
        ui[0] = ((double)rand() / RAND_MAX - 0.5) * 0.6; ui[1] = ((double)rand() / RAND_MAX - 0.5) * 0.2;
        udi[0] = ((double)rand() / RAND_MAX - 0.5); udi[1] = ((double)rand() / RAND_MAX - 0.5);
        qi[0] = (double)rand() / RAND_MAX - 0.5; qi[1] = (qi[0] * sin(ui[0]) + p[1] + ui[1]) / cos(ui[0]); qi[2] = 0.0;
        vi[0] = 2.0 * ((double)rand() / RAND_MAX - 0.5); vi[2] = 20.0 * ((double)rand() / RAND_MAX - 0.5);
        vi[1] = -1.0 - 3.0 * (double)rand() / RAND_MAX; /* falling onto the table */
        {
            const double sigma = sin(ui[0]) * vi[0] - cos(ui[0]) * vi[1] + udi[0] * (qi[0] * cos(ui[0]) + qi[1] * sin(ui[0])) + udi[1];
            if (!(sigma > 0.1)) { udi[0] = 0.0; udi[1] = 0.0; }
        }
    }
    for (pass = 0; pass < %(passes)d; ++pass) {
        for (k = 0; k < 3; ++k) {
            double t0 = now();
            for (i = 0; i < n; ++i) {
                int s;
                if (k == 0) s = bouncing_disk_table_reset(q + 3 * i, v + 3 * i, u + 2 * i, ud + 2 * i, p, out + 3 * i);
                else if (k == 1) s = handwritten_disk_reset(q + 3 * i, v + 3 * i, u + 2 * i, ud + 2 * i, p, out + 3 * i);
                else {
                    const casadi_real *arg[5]; casadi_real *res[1];
                    arg[0] = q + 3 * i; arg[1] = v + 3 * i; arg[2] = u + 2 * i; arg[3] = ud + 2 * i; arg[4] = p; res[0] = out + 3 * i;
                    s = naive_reset(arg, res, iw, w, 0);
                }
                bad += s != 0;
            }
            {
                double dt = now() - t0;
                if (dt < best[k]) best[k] = dt;
            }
            for (i = 0; i < 3 * n; i += 997) check += out[i];
        }
    }
    /* agreement of the three on every state */
    for (i = 0; i < n; ++i) {
        double a[3], b[3], c[3];
        const casadi_real *arg[5]; casadi_real *res[1];
        bouncing_disk_table_reset(q + 3 * i, v + 3 * i, u + 2 * i, ud + 2 * i, p, a);
        handwritten_disk_reset(q + 3 * i, v + 3 * i, u + 2 * i, ud + 2 * i, p, b);
        arg[0] = q + 3 * i; arg[1] = v + 3 * i; arg[2] = u + 2 * i; arg[3] = ud + 2 * i; arg[4] = p; res[0] = c;
        naive_reset(arg, res, iw, w, 0);
        for (k = 0; k < 3; ++k) {
            double sc = fabs(a[k]) > 1.0 ? fabs(a[k]) : 1.0;
            if (fabs(a[k] - b[k]) / sc > maxdiff[0]) maxdiff[0] = fabs(a[k] - b[k]) / sc;
            if (fabs(a[k] - c[k]) / sc > maxdiff[1]) maxdiff[1] = fabs(a[k] - c[k]) / sc;
        }
    }
    printf("{\"generated\": %%.6e, \"handwritten\": %%.6e, \"casadi_naive\": %%.6e, \"bad\": %%d, \"diff_hand\": %%.3e, \"diff_naive\": %%.3e, \"check\": %%.6e}\n",
           best[0], best[1], best[2], bad, maxdiff[0], maxdiff[1], check);
    return 0;
}
"""


def run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr}")
    return proc


def reset_comparison(tmp: Path) -> dict[str, float]:
    gen = ROOT / "generated" / "bouncing_disk"
    f = naive_casadi_reset()
    cg = ca.CodeGenerator("naive_reset.c", {"with_header": True})
    cg.add(f)
    cg.generate(str(tmp) + "/")
    (tmp / "driver.c").write_text(DRIVER % {"n": N_STATES, "passes": PASSES})
    exe = tmp / "bench"
    sources = [
        str(tmp / "driver.c"),
        str(gen / "bouncing_disk.c"),
        str(ROOT / "benchmarks/c/handwritten_disk_reset.c"),
        str(tmp / "naive_reset.c"),
    ]
    run(["cc", *FLAGS, "-std=c99", "-I", str(gen), "-I", str(tmp), *sources, "-o", str(exe), "-lm"], tmp)
    out = json.loads(run([str(exe)], tmp).stdout)
    return out


POINCARE_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "bouncing_disk.h"
int handwritten_disk_poincare(const double *x, const double *u_prev, const double *u, const double *ud, const double *p, double *x_next);
static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }
static double unif(void) { return (double)rand() / RAND_MAX - 0.5; }
int main(void) {
    const long n = %(n)d;
    double *x = malloc(sizeof(double) * 5 * n), *up = malloc(sizeof(double) * 2 * n);
    double *u = malloc(sizeof(double) * 2 * n), *ud = malloc(sizeof(double) * 2 * n);
    double *out = malloc(sizeof(double) * 5 * n);
    const double p[4] = {1.0, 0.1, 0.005, 9.81};
    double best[2] = {1e30, 1e30}, check = 0.0, maxdiff = 0.0;
    long i; int pass, k, bad = 0;
    srand(2);
    for (i = 0; i < n; ++i) {
        double *xi = x + 5 * i, *upi = up + 2 * i, *ui = u + 2 * i, *udi = ud + 2 * i;
        upi[0] = 0.6 * unif(); upi[1] = 0.2 * unif();
        ui[0] = upi[0] + 0.1 * unif(); ui[1] = upi[1] - 0.05;        /* the table dropped: strictly below it */
        udi[0] = unif(); udi[1] = unif();
        xi[0] = unif(); xi[1] = 0.0; xi[2] = 2.0 * unif(); xi[4] = 20.0 * unif();
        xi[3] = (xi[2] * sin(upi[0]) + 0.5 + 2.0 * (unif() + 0.5)) / cos(upi[0]);   /* leaving the table */
    }
    for (pass = 0; pass < %(passes)d; ++pass) {
        for (k = 0; k < 2; ++k) {
            double t0 = now();
            for (i = 0; i < n; ++i) {
                int s = k == 0 ? bouncing_disk_table_poincare(x + 5 * i, up + 2 * i, u + 2 * i, ud + 2 * i, p, out + 5 * i)
                               : handwritten_disk_poincare(x + 5 * i, up + 2 * i, u + 2 * i, ud + 2 * i, p, out + 5 * i);
                bad += s != 0;
            }
            {
                double dt = now() - t0;
                if (dt < best[k]) best[k] = dt;
            }
            for (i = 0; i < 5 * n; i += 997) check += out[i];
        }
    }
    for (i = 0; i < n; ++i) {
        double a[5], b[5];
        bouncing_disk_table_poincare(x + 5 * i, up + 2 * i, u + 2 * i, ud + 2 * i, p, a);
        handwritten_disk_poincare(x + 5 * i, up + 2 * i, u + 2 * i, ud + 2 * i, p, b);
        for (k = 0; k < 5; ++k) {
            double sc = fabs(a[k]) > 1.0 ? fabs(a[k]) : 1.0;
            if (fabs(a[k] - b[k]) / sc > maxdiff) maxdiff = fabs(a[k] - b[k]) / sc;
        }
    }
    printf("{\"generated\": %%.6e, \"handwritten\": %%.6e, \"bad\": %%d, \"diff\": %%.3e, \"check\": %%.6e}\n",
           best[0], best[1], bad, maxdiff, check);
    return 0;
}
"""


def poincare_comparison(tmp: Path) -> dict[str, float]:
    gen = ROOT / "generated" / "bouncing_disk"
    (tmp / "pdriver.c").write_text(POINCARE_DRIVER % {"n": N_STATES, "passes": PASSES})
    exe = tmp / "pbench"
    sources = [
        str(tmp / "pdriver.c"),
        str(gen / "bouncing_disk.c"),
        str(ROOT / "benchmarks/c/handwritten_disk_reset.c"),
        str(ROOT / "benchmarks/c/handwritten_disk_poincare.c"),
    ]
    run(["cc", *FLAGS, "-std=c99", "-I", str(gen), *sources, "-o", str(exe), "-lm"], tmp)
    return json.loads(run([str(exe)], tmp).stdout)


FUNC_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "%(model)s.h"
static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }
#define N 256
#define REPS 200
static double in[N][6][64];
int main(void) {
    long i, rep; int j, k, guard, ok; double t0, dt, out[8][512];
    int st[4];
    srand(3);
    for (i = 0; i < N; ++i) for (j = 0; j < 6; ++j) for (k = 0; k < 64; ++k) in[i][j][k] = 2.0 * rand() / RAND_MAX - 1.0;
%(calls)s
    (void)guard; (void)st;
    return 0;
}
"""


def driver(tmp: Path, mdir: Path, stem: str, source: str) -> Path:
    """Compile the C driver ``source`` with the generated model in ``mdir`` into ``tmp/stem``."""
    (tmp / f"{stem}.c").write_text(source)
    exe = tmp / stem
    model = mdir.name
    run(
        [
            "cc",
            *FLAGS,
            "-std=c99",
            "-I",
            str(mdir),
            str(tmp / f"{stem}.c"),
            str(mdir / f"{model}.c"),
            "-o",
            str(exe),
            "-lm",
        ],
        tmp,
    )
    return exe


def model_dirs() -> list[tuple[Path, dict[str, Any]]]:
    """The generated model directories (their manifests name a model) with their manifests."""
    out = []
    for mdir in sorted(p for p in (ROOT / "generated").iterdir() if (p / "manifest.json").is_file()):
        man = json.loads((mdir / "manifest.json").read_text())
        if "model" in man:  # the report and figures directories carry manifests too
            out.append((mdir, man))
    return out


def per_function(tmp: Path) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for mdir, man in model_dirs():
        name = man["model"]
        calls = []
        for fn in man["functions"]:
            args = [f"in[i][{j}]" for j in range(len(fn["inputs"]))]
            args += [f"out[{j}]" for j in range(len(fn["outputs"]))]
            if fn.get("reports_guard"):
                args.append("&guard")
            p_index = [j for j, a in enumerate(fn["inputs"]) if a["name"] == "p"]
            setp = ""
            if p_index:
                vals = man_defaults(name)
                setp = " ".join(f"in[i][{p_index[0]}][{k}] = {v!r};" for k, v in enumerate(vals))
            calls.append(
                f"    for (i = 0; i < N; ++i) {{ {setp} }}\n"
                f"    ok = 0; t0 = now(); for (rep = 0; rep < REPS; ++rep) for (i = 0; i < N; ++i) ok += {fn['name']}({', '.join(args)}) == 0; dt = now() - t0;\n"
                f'    printf("%s %%.2f %%.3f\\n", 1e9 * dt / (N * REPS), (double)ok / (N * REPS));\n' % fn["name"]
            )
        exe = driver(tmp, mdir, f"{name}_fn", FUNC_DRIVER % {"model": name, "calls": "\n".join(calls)})
        timing: dict[str, tuple[float, float]] = {}
        for line in run([str(exe)], tmp).stdout.splitlines():
            fname, ns_text, ok_text = line.split()
            timing[fname] = (float(ns_text), float(ok_text))
        for fn in man["functions"]:
            ns, okf = timing[fn["name"]]
            rows.append({"model": name, "function": fn["name"], "ops": fn["ops"], "ns": ns, "ok": okf})
        t0 = time.perf_counter()
        run(["cc", "-std=c99", "-O2", "-c", str(mdir / f"{name}.c"), "-o", str(tmp / f"{name}.o")], tmp)
        rows.append({"model": name, "function": f"(compile {name}.c at -O2)", "compile_s": time.perf_counter() - t0})
    return rows


def valid_inputs(name: str, mdir: Path, tmp: Path, count: int = 256) -> dict[str, list[list[np.ndarray]]]:
    """For every function of the model: up to ``count`` input sets on which the compiled function
    returns OK (resets: approaching states on the guard; flights: post-impact states; return maps:
    post-impact section states; the rest: random inputs in [-1, 1]), at default parameters."""
    import derive
    from derive.evaluate import ResetEvaluator
    from derive.impact import derive_reset
    from derive.poincare import PoincareMap
    from impactgen.runtime.cbuild import CLibrary, build
    from verify.reference import sample_impacts

    model = derive.load_builtin(name)
    p = np.array(model.parameter_values)
    lib = CLibrary(mdir, build(mdir, output=tmp / f"lib{name}_valid.so"))
    impacts = {g.name: sample_impacts(model, g.name, 2 * count, seed=11) for g in model.guards}
    post: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = {}
    for g in model.guards:
        reset = ResetEvaluator(derive_reset(model, g.name), p)
        post[g.name] = []
        for q, v, u, ud in impacts[g.name]:
            r = reset(q, v, u, ud)
            if r.qd_plus is not None:
                post[g.name].append((q, r.qd_plus, u, ud))
    symbols = [*model.coordinates, *model.velocities]
    rng = np.random.default_rng(12)
    out: dict[str, list[list[np.ndarray]]] = {}
    for fn in lib.manifest["functions"]:
        fname, names = fn["name"], [a["name"] for a in fn["inputs"]]
        guard = next((g.name for g in model.guards if fname.startswith(f"{name}_{g.name}_")), None)
        cands: list[list[np.ndarray]] = []
        if names == ["q", "qd_minus", "u", "ud", "p"] and guard is not None:
            cands = [[q, v, u, ud, p] for q, v, u, ud in impacts[guard]]
        elif fn["kind"] == "flight":
            cands = [[q, v, u, p] for g in model.guards for q, v, u, _ in post[g.name]]
        elif fn["kind"] == "poincare" and guard is not None:
            section = PoincareMap(model, [guard]).section
            assert section is not None
            for q, v, u, ud in post[guard]:
                z = dict(zip(symbols, [*q, *v], strict=True))
                x = np.array([z[sym] for sym in section.state], dtype=float)
                cands.append([x, u, u, ud, p])
        else:
            cands = [
                [rng.uniform(-1, 1, a["size"]) if a["name"] != "p" else p for a in fn["inputs"]] for _ in range(count)
            ]
        ok = [c for c in cands if lib.call(fname, *c).status == 0]
        out[fname] = ok[:count]
    return out


def per_function_valid(tmp: Path) -> list[dict[str, Any]]:
    """Every function on valid inputs only (all return OK), 256 sets cycled 200 times."""
    rows: list[dict[str, Any]] = []
    for mdir, man in model_dirs():
        name = man["model"]
        sets = valid_inputs(name, mdir, tmp)
        decls, calls = [], []
        for k, fn in enumerate(man["functions"]):
            ins = sets[fn["name"]]
            if not ins:
                rows.append({"model": name, "function": fn["name"], "ops": fn["ops"], "ns": None, "n": 0})
                continue
            n = len(ins)
            for j, a in enumerate(fn["inputs"]):
                size = max(a["size"], 1)
                vals = ", ".join(repr(float(v)) for c in ins for v in (c[j] if a["size"] else [0.0]))
                decls.append(f"static const double v{k}_{j}[{n * size}] = {{{vals}}};")
            args = [
                f"v{k}_{j} + (i % {n}) * {max(a['size'], 1)}" if a["size"] else "NULL"
                for j, a in enumerate(fn["inputs"])
            ]
            args += [f"out[{j}]" for j in range(len(fn["outputs"]))]
            if fn.get("reports_guard"):
                args.append("&guard")
            calls.append(
                f"    ok = 0; t0 = now(); for (rep = 0; rep < REPS; ++rep) for (i = 0; i < N; ++i) "
                f"ok += {fn['name']}({', '.join(args)}) == 0; dt = now() - t0;\n"
                f'    printf("{fn["name"]} %.2f %.3f {n}\\n", 1e9 * dt / (N * REPS), (double)ok / (N * REPS));\n'
            )
        src = VALID_DRIVER % {"model": name, "decls": "\n".join(decls), "calls": "\n".join(calls)}
        exe = driver(tmp, mdir, f"{name}_valid", src)
        for line in run([str(exe)], tmp).stdout.splitlines():
            fname, ns_text, ok_text, n_text = line.split()
            fn = next(f for f in man["functions"] if f["name"] == fname)
            assert float(ok_text) == 1.0, (fname, ok_text)  # valid inputs: every call OK
            rows.append({"model": name, "function": fname, "ops": fn["ops"], "ns": float(ns_text), "n": int(n_text)})
    return rows


VALID_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "%(model)s.h"
static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }
#define N 256
#define REPS 200
%(decls)s
int main(void) {
    long i, rep; int guard, ok; double t0, dt, out[8][512];
%(calls)s
    (void)guard;
    return 0;
}
"""


def man_defaults(name: str) -> list[float]:
    import derive

    return derive.load_builtin(name).parameter_values


def main() -> int:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        res = reset_comparison(tmp)
        pres = poincare_comparison(tmp)
        valid = per_function_valid(tmp)
        rows = per_function(tmp)
    ns = {k: 1e9 * res[k] / N_STATES for k in ("generated", "handwritten", "casadi_naive")}
    lines = [
        "## Generated C (impactgen.runtime.codegen)",
        "",
        "Command: `make bench` (runs `python benchmarks/codegen_bench.py`).",
        f"Machine: {machine()}; compiler `cc` ({platform.machine()}), flags `{' '.join(FLAGS)}` for every implementation.",
        "",
        f"The bouncing disk's `table` reset (general u, u_dot, v_dot) on {N_STATES:,} random approaching states, "
        f"best of {PASSES} passes, all three in one executable:",
        "",
        "| implementation | ns per call | ratio to generated | target | max rel. difference to generated |",
        "|---|---:|---:|---|---:|",
        f"| generated (`bouncing_disk_table_reset`) | {ns['generated']:.2f} | 1.00 | | |",
        f"| hand-written (`benchmarks/c/handwritten_disk_reset.c`) | {ns['handwritten']:.2f} | {ns['handwritten'] / ns['generated']:.2f} | generated within 1.5x: {'met' if ns['generated'] <= 1.5 * ns['handwritten'] else 'NOT met'} | {res['diff_hand']:.1e} |",
        f"| CasADi CodeGenerator, naive transcription (`ca.inv`, projection, quadratic formula) | {ns['casadi_naive']:.2f} | {ns['casadi_naive'] / ns['generated']:.2f} | generated >= 10x faster: {'met' if ns['casadi_naive'] >= 10 * ns['generated'] else 'NOT met'} | {res['diff_naive']:.1e} |",
        "",
        f"Calls that did not return OK: {res['bad']} (of {3 * PASSES * N_STATES:,}).",
        "",
        "The generated reset does more than the other two: it checks every input for finiteness and that the",
        "state is on the guard (|h| / (1 + max|q|) < GUARD_TOL, derive/tolerances.py; one more evaluation of h);",
        "the hand-written one checks the approach and a finite result only, the CasADi transcription nothing.",
        "",
        "Why the naive CasADi transcription is not 10x slower: CasADi's SX builds a scalar expression",
        "graph, so `ca.inv` of the disk's diagonal 3x3 mass matrix is three reciprocals (the zeros are",
        "structural), products with structural zeros vanish, and its code generator emits straight-line",
        f"code with shared subexpressions. Here it takes {ns['casadi_naive'] / ns['generated']:.2f}x the generated "
        "reset's time (its extra work: a second evaluation of",
        "sin/cos, the projection's divisions, the general quadratic formula; against the generated code's checks).",
        "For this model the target",
        "is not met and would only be met against a transcription that defeats SX (dense run-time linear",
        "algebra in MX), which would not be a fair 'first attempt'. The generated code's advantage grows",
        "with dense mass matrices, where impactgen cancels det M from q_dot^+ (derive/impact.py).",
        "",
        f"The disk's return map to the table (`bouncing_disk_table_poincare`: lift with u_prev, ballistic flight "
        f"with u, constrained reset with (u, u_dot)) on {N_STATES:,} random post-impact states below a moved table, "
        f"best of {PASSES} passes, both in one executable:",
        "",
        "| implementation | ns per call | ratio to generated | target | max rel. difference to generated |",
        "|---|---:|---:|---|---:|",
        f"| generated (`bouncing_disk_table_poincare`) | {1e9 * pres['generated'] / N_STATES:.2f} | 1.00 | | |",
        f"| hand-written (`benchmarks/c/handwritten_disk_poincare.c`) | {1e9 * pres['handwritten'] / N_STATES:.2f} | "
        f"{pres['handwritten'] / pres['generated']:.2f} | generated within 1.2x: "
        f"{'met' if pres['generated'] <= 1.2 * pres['handwritten'] else 'NOT met'} | {pres['diff']:.1e} |",
        "",
        f"Calls that did not return OK: {pres['bad']} (of {2 * PASSES * N_STATES:,}). Issue 15 section 4 targets: the reset "
        f"within 1.1x of the hand-written one: {'met' if ns['generated'] <= 1.1 * ns['handwritten'] else 'NOT met'} "
        f"({ns['generated'] / ns['handwritten']:.2f}x); the map within 1.2x: "
        f"{'met' if pres['generated'] <= 1.2 * pres['handwritten'] else 'NOT met'} ({pres['generated'] / pres['handwritten']:.2f}x).",
        "",
        "Every emitted function on valid inputs only (every call returns OK: approaching states on the guard",
        "for resets, post-impact states for flights, post-impact section states for the return maps, random",
        "inputs in [-1, 1] for the rest; default parameters), the sets cycled 200 times: ns per call, the",
        "number of distinct input sets and the operation count (each distinct subexpression once, derive/size.py):",
        "",
        "| model | function | ops | ns/call | input sets |",
        "|---|---|---:|---:|---:|",
    ]
    for r in valid:
        ns_txt = f"{float(r['ns']):.1f}" if r["ns"] is not None else "— (no valid input sampled)"
        lines.append(f"| {r['model']} | `{r['function']}` | {r['ops']} | {ns_txt} | {r['n']} |")
    lines += [
        "",
        "The early-exit mix, separately: every function on 256 random inputs in [-1, 1] (default parameters)",
        "cycled 200 times, with the fraction of calls returning OK (random inputs are almost never on a",
        "guard, so the `_reset` rows time the on-guard check's early DOMAIN exit), and the compile time of",
        "each generated file:",
        "",
        "| model | function | ops | ns/call | OK fraction |",
        "|---|---|---:|---:|---:|",
    ]
    for r in rows:
        if "compile_s" in r:
            lines.append(f"| {r['model']} | {r['function']} | | {float(r['compile_s']):.2f} s | |")
        else:
            lines.append(
                f"| {r['model']} | `{r['function']}` | {r['ops']} | {float(r['ns']):.1f} | {float(r['ok']):.2f} |"
            )
    section = "\n".join(lines) + "\n"
    write_section(ROOT / "docs" / "benchmarks.md", "## Generated C (impactgen.runtime.codegen)", section)
    print(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
