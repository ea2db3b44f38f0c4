"""The generated numerical flight (issue 15, section 2): adaptive DOP853 in C with dense output,
event location refined to rounding, user options and the statuses of the new endings.

Independent checks: SciPy's ``solve_ivp`` (DOP853 at rtol = atol = 1e-13, terminal events,
the right-hand side evaluated from the model's SymPy mass matrix and forcing with NumPy's
solve) on every model of the test corpus whose flight is numerical and on a 4-link pendulum
with a dense mass matrix; the energy of the generated energy function along 100 impacts of
the triple pendulum against an elastic wall; and a narrow obstacle crossed within one step,
which SciPy's end-of-step event detection misses and a fine-step SciPy run finds.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import derive
from derive.zoo import n_link_pendulum
from impactgen.runtime import codegen
from impactgen.runtime.cbuild import CLibrary, FlightOptions, compiler
from tests.paths import TESTS
from tests.rk_helpers import NUMERICAL, Reference, build_lib, post_impact_starts

MODELS = TESTS / "models"
STATUS = codegen.STATUS
OK, NO_IMPACT = STATUS["IMPACTGEN_OK"], STATUS["IMPACTGEN_NO_IMPACT"]
STEP_LIMIT, STEP_UNDERFLOW = STATUS["IMPACTGEN_STEP_LIMIT"], STATUS["IMPACTGEN_STEP_UNDERFLOW"]
BAD_OPTIONS = STATUS["IMPACTGEN_BAD_OPTIONS"]

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")

NARROW = """
name = "narrow_peg"
description = "a pendulum swinging through a narrow peg, the guard h = w^2 - (th - a)^2"
coordinates = ["th"]
lagrangian = "m*l**2/2*th_dot**2 + m*g*l*cos(th)"
[parameters]
m = 1.0
l = 1.0
g = 9.81
a = 0.3
w = {w}
[[guards]]
name = "peg"
h = "w**2 - (th - a)**2"
"""

BLOWUP = """
name = "blowup"
description = "L = exp(-2 x) x_dot^2 / 2: x_ddot = x_dot^2, x = -log(1 - t) escapes at t = 1"
coordinates = ["x"]
lagrangian = "exp(-2*x)*x_dot**2/2"
[parameters]
b = 50.0
[[guards]]
name = "far"
h = "x - b"
"""


@pytest.fixture(scope="module")
def libs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[derive.ImpactModel, CLibrary]]:
    out = {}
    for name in NUMERICAL:
        model = derive.load(MODELS / f"{name}.toml")
        out[name] = (model, build_lib(model, tmp_path_factory.mktemp(name)))
    dense = n_link_pendulum(4)
    out[dense.name] = (dense, build_lib(dense, tmp_path_factory.mktemp(dense.name)))
    return out


@pytest.mark.parametrize("name", [*NUMERICAL, "pendulum_4"])
def test_flight_agrees_with_scipy_events(name: str, libs: dict) -> None:
    """Impact time and state to 1e-9 against SciPy's DOP853 with events (flights up to 3 s)."""
    model, lib = libs[name]
    ref = Reference(model)
    p = np.array(model.parameter_values)
    starts = post_impact_starts(model, lib, 40, seed=5)[:12]
    if name == "pendulum_4":  # random starts above its floor (h < 0)
        rng = np.random.default_rng(3)
        starts = [(rng.uniform(-1.0, 1.0, 4), rng.normal(size=4), np.zeros(0)) for _ in range(40)]
        starts = [s for s in starts if lib.call("pendulum_4_floor_h", s[0], [], p).outputs["h"][0] < 0][:12]
    compared = 0
    for q, v, u in starts:
        expected = ref(q, v, u, p, 3.0)
        c = lib.call(f"{model.name}_flight", q, v, u, p)
        if expected is None:
            assert c.status in (NO_IMPACT, OK)
            if c.status == OK:
                assert c.outputs["t_hit"][0] > 3.0 - 1e-9
            continue
        t_ref, z_ref, k_ref = expected
        assert c.status == OK, (q, v, c)
        assert c.guard == k_ref
        assert abs(c.outputs["t_hit"][0] - t_ref) <= 1e-9 * (1 + t_ref)
        z = np.concatenate([c.outputs["q1"], c.outputs["qd1"]])
        assert np.max(np.abs(z - z_ref)) <= 1e-9 * (1 + np.max(np.abs(z_ref)))
        compared += 1
    assert compared >= 4, f"only {compared} flights of {name} reached a guard within 3 s"


def test_triple_pendulum_keeps_its_energy_over_100_impacts(libs: dict) -> None:
    """The chain of three links against the elastic wall, through the C flight and the C reset at
    the default options: the energy stays within 1e-10 (relative) of its start over 100 impacts."""
    model, lib = libs["chain3_wall"]
    p = np.array(model.parameter_values)
    for q, v, _ in post_impact_starts(model, lib, 10, seed=2):
        e0 = lib.call("chain3_wall_energy", q, v, p).outputs["E"][0]
        drift, impacts = 0.0, 0
        while impacts < 100:
            fl = lib.call("chain3_wall_flight", q, v, [], p)
            if fl.status != OK:
                break
            q = fl.outputs["q1"]
            rr = lib.call("chain3_wall_wall_reset", q, fl.outputs["qd1"], [], [], p)
            assert rr.status == OK
            v = rr.outputs["qd_plus"]
            e = lib.call("chain3_wall_energy", q, v, p).outputs["E"][0]
            drift = max(drift, abs(e - e0) / abs(e0))
            impacts += 1
        if impacts == 100:
            assert drift <= 1e-10, drift
            return
    pytest.fail("no start of the triple pendulum reached 100 impacts within the horizon")


def test_options(libs: dict) -> None:
    """NULL is the documented defaults; each option acts; out-of-range options are refused."""
    model, lib = libs["chain3_wall"]
    p = np.array(model.parameter_values)
    q, v, _ = post_impact_starts(model, lib, 4, seed=5)[0]
    name = "chain3_wall_flight"
    base = lib.call(name, q, v, [], p)
    assert base.status == OK
    same = lib.call(name, q, v, [], p, options=FlightOptions.defaults())
    for k in base.outputs:
        np.testing.assert_array_equal(same.outputs[k], base.outputs[k])
    loose = lib.call(name, q, v, [], p, options=FlightOptions.defaults(rtol=1e-6, atol=1e-6))
    assert loose.status == OK and 0 < abs(loose.outputs["t_hit"][0] - base.outputs["t_hit"][0]) < 1e-4
    stepped = lib.call(name, q, v, [], p, options=FlightOptions.defaults(h0=1e-4, h_max=1e-2))
    assert stepped.status == OK and abs(stepped.outputs["t_hit"][0] - base.outputs["t_hit"][0]) < 1e-10
    t_hit = base.outputs["t_hit"][0]
    assert lib.call(name, q, v, [], p, options=FlightOptions.defaults(t_max=0.5 * t_hit)).status == NO_IMPACT
    assert lib.call(name, q, v, [], p, options=FlightOptions.defaults(max_steps=2)).status == STEP_LIMIT
    for bad in (
        {"rtol": 0.0},
        {"rtol": 1e-17},
        {"rtol": math.nan},
        {"rtol": 1.0},
        {"atol": -1e-9},
        {"atol": math.inf},
        {"t_max": 0.0},
        {"t_max": math.inf},
        {"max_steps": 0},
        {"h0": -1.0},
        {"h_max": math.nan},
    ):
        r = lib.call(name, q, v, [], p, options=FlightOptions.defaults(**bad))
        assert r.status == BAD_OPTIONS, bad
        assert all(np.isnan(x).all() for x in r.outputs.values())  # outputs untouched
    with pytest.raises(ValueError, match="unknown flight options"):
        FlightOptions.defaults(max_step=1.0)


@pytest.mark.parametrize("w", [0.02, 0.05])
def test_a_guard_crossed_within_one_step_is_found(w: float, tmp_path: Path) -> None:
    """A peg 2w wide, passed at about 4.9 rad/s in a fraction of one DOP853 step: the generated flight
    samples the guard on the dense output and finds the entry, where SciPy's end-of-step detection
    at the same tolerance misses it; both agree with SciPy at a 1e-4 step bound to 1e-12."""
    model = derive.loads(NARROW.format(w=w))
    lib = build_lib(model, tmp_path)
    p = np.array(model.parameter_values)
    ref = Reference(model)
    q, v = np.array([-1.0]), np.array([4.0])
    fine = ref(q, v, np.zeros(0), p, 10.0, max_step=1e-4)
    coarse = ref(q, v, np.zeros(0), p, 10.0, tol=1e-12)  # the generated flight's default tolerances
    assert fine is not None and (coarse is None or coarse[0] > fine[0] + 0.1)  # SciPy alone misses it
    c = lib.call("narrow_peg_flight", q, v, [], p)
    assert c.status == OK and abs(c.outputs["t_hit"][0] - fine[0]) < 1e-12
    # Narrower than a quarter step: seen once the step is bounded (h_max).
    narrow = derive.loads(NARROW.format(w=0.004))
    lib4 = build_lib(narrow, tmp_path / "n4")
    p4 = np.array(narrow.parameter_values)
    fine4 = Reference(narrow)(q, v, np.zeros(0), p4, 10.0, max_step=1e-4)
    assert fine4 is not None
    assert lib4.call("narrow_peg_flight", q, v, [], p4).status == NO_IMPACT
    bounded = lib4.call("narrow_peg_flight", q, v, [], p4, options=FlightOptions.defaults(h_max=1e-3))
    assert bounded.status == OK and abs(bounded.outputs["t_hit"][0] - fine4[0]) < 1e-12


def test_a_flow_that_escapes_in_finite_time_is_a_step_underflow(tmp_path: Path) -> None:
    """x_ddot = x_dot^2 from x_dot = 1 escapes at t = 1, before x reaches the guard at 50: the step
    shrinks to 10 ulp of t and the flight ends with IMPACTGEN_STEP_UNDERFLOW, not a hang or a NaN."""
    model = derive.loads(BLOWUP)
    lib = build_lib(model, tmp_path)
    r = lib.call("blowup_flight", [0.0], [1.0], [], [50.0])
    assert r.status == STEP_UNDERFLOW
    assert all(np.isnan(x).all() for x in r.outputs.values())


DRIVER = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "chain3_wall.h"
static double pick(int k)
{
    switch (k % 7) {
    case 0: return NAN; case 1: return INFINITY; case 2: return -1e300;
    case 3: return 1e300; case 4: return 0.0; default: return (double)rand() / RAND_MAX * 4.0 - 2.0;
    }
}
int main(void)
{
    const double p[4] = {1.0, 0.4, 9.81, 0.5};
    double q[3], v[3], t, q1[3], v1[3];
    int it, i, guard, count[10] = {0};
    srand(11);
    for (it = 0; it < 200; ++it) {
        impactgen_flight_options o = IMPACTGEN_FLIGHT_OPTIONS_DEFAULT;
        int s;
        for (i = 0; i < 3; ++i) {
            q[i] = (it % 4 == 0) ? pick(rand()) : ((double)rand() / RAND_MAX - 0.5);
            v[i] = (it % 4 == 1) ? pick(rand()) : ((double)rand() / RAND_MAX * 6.0 - 3.0);
        }
        o.t_max = 1.0;
        switch (it % 5) {
        case 0: o.rtol = pick(rand()); break;
        case 1: o.h_max = pick(rand()); break;
        case 2: o.h0 = fabs(pick(rand())); break;
        case 3: o.max_steps = rand() % 50; break;
        default: break;
        }
        s = chain3_wall_flight(q, v, NULL, p, (it % 2) ? &o : NULL, &t, q1, v1, &guard);
        if (s < 0 || s > 9) return 1;
        count[s] += 1;
    }
    for (i = 0; i < 10; ++i) printf("%d ", count[i]);
    printf("\n");
    return 0;
}
"""


@pytest.mark.slow
def test_numerical_flight_is_sanitizer_clean_on_hostile_inputs(libs: dict, tmp_path: Path) -> None:
    """Random, NaN, infinite and huge states and options through the DOP853 flight under
    AddressSanitizer and UBSan: every call returns a known status, with no report."""
    import subprocess

    from impactgen.runtime.cbuild import SANITIZE_FLAGS

    _, lib = libs["chain3_wall"]
    (tmp_path / "driver.c").write_text(DRIVER)
    exe = tmp_path / "driver"
    cc = compiler()
    assert cc is not None
    cmd = [str(cc), "-std=c99", *SANITIZE_FLAGS, "-O1", "-g", "-I", str(lib.directory), str(tmp_path / "driver.c")]
    cmd += [str(lib.directory / "chain3_wall.c"), "-o", str(exe), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 and "asan" in r.stderr.lower():
        pytest.skip(f"sanitizer runtime unavailable: {r.stderr[:200]}")
    assert r.returncode == 0, r.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and not run.stderr, run.stderr[-2000:]
    counts = [int(c) for c in run.stdout.split()]
    assert sum(counts) == 200
    for status in ("IMPACTGEN_OK", "IMPACTGEN_DOMAIN", "IMPACTGEN_BAD_OPTIONS", "IMPACTGEN_STEP_LIMIT"):
        assert counts[STATUS[status]] > 0, (status, counts)
