"""Periodic motions through contact phases and their return map (issue 16 §4; derive.contact
contact_orbit, ``impactgen stability --through-contact``).

The ball on the vibrating table that chatters to rest, rides the table and lifts off where
sin(omega t) = 1 / Gamma (whatever its arrival) is a sticking solution: every neighbouring start
lifts off as the same motion, so the return map is constant and its multipliers are 0. The
lift-off phase is checked against that closed form; a start that never lifts off, a start off the
cycle and bad options end with one line.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import derive
from derive.contact import NoContactCycle, contact_orbit, simulate
from impactgen import cli
from impactgen.runtime import compiled
from impactgen.runtime.cbuild import compiler
from tests.paths import ROOT, TESTS

TABLE = derive.load_builtin("vibrating_table")
MODELS = TESTS / "models"


def _p(gamma: float, e: float) -> list[float]:
    d = {s.name: v for s, v in TABLE.defaults.items()}
    d.update(e=e, A=gamma * d["g"] / d["omega"] ** 2)
    return [d[s.name] for s in TABLE.parameters]


def test_sticking_cycle_is_superstable() -> None:
    """Gamma = 1.05, e = 0.5 (just above Gamma_1 = pi (1 - e) / (1 + e) = 1.047): the release at
    5 cm chatters every period; the return map's multipliers vanish. (The claim
    table.sticking.superstable checks three (Gamma, e) the same way; tests/verify/test_verify.py its verdict.)"""
    gamma, e = 1.05, 0.5
    omega = TABLE.defaults[next(s for s in TABLE.parameters if s.name == "omega")]
    period = 2 * math.pi / omega
    orbit = contact_orbit(TABLE, [0.05], [0.0], t_end=3.0, p=_p(gamma, e))
    assert orbit.guard == "table" and orbit.periods == 1
    assert orbit.cycle == pytest.approx(period, rel=1e-12)
    assert orbit.residual < 1e-12
    assert orbit.jacobian.shape == (3, 3)  # (y, y_dot, t)
    assert float(np.max(np.abs(orbit.multipliers))) < 1e-6
    phase = orbit.liftoffs[-1] - period * math.floor(orbit.liftoffs[-1] / period)
    assert gamma * math.sin(omega * phase) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
def test_sticking_cycle_with_contact_phases_in_c() -> None:
    """The cycle at Gamma = 1.5, e = 0.3 (below Gamma_1 = 1.69 there), its contact phases in the
    generated C: one lift-off per period, at the closed-form phase, multipliers 0."""
    gamma = 1.5
    omega = TABLE.defaults[next(s for s in TABLE.parameters if s.name == "omega")]
    period = 2 * math.pi / omega
    cc = contact_orbit(
        TABLE, [0.05], [0.0], t_end=3.0, p=_p(gamma, 0.3), contact_mode=lambda g: compiled.contact_mode(TABLE, g)
    )
    assert cc.periods == 1 and cc.residual < 1e-12
    phases = [t - period * math.floor(t / period) for t in cc.liftoffs[1:]]
    np.testing.assert_allclose([gamma * math.sin(omega * ph) for ph in phases], 1.0, atol=1e-12)
    assert float(np.max(np.abs(cc.multipliers))) < 1e-6


def test_no_cycle_without_liftoff() -> None:
    """The Newton ball on a fixed floor comes to rest and stays: no lift-off, no cycle."""
    ball = derive.load(MODELS / "ball_newton.toml")
    with pytest.raises(NoContactCycle, match="lifts off 0 time"):
        contact_orbit(ball, [1.0], [0.0], t_end=6.0)


def test_leaving_a_curved_guard_at_liftoff() -> None:
    """A particle dropped on a frictionless dome chatters to rest relative to it, slides, and leaves
    where g cos(th) = v^2 / R, with v^2 = v_a^2 + 2 g R (cos(th_a) - cos(th)) from the
    accumulation (th_a, v_a); the closed-form flight after the lift-off (h = h' = h'' = 0 there)
    is not taken for a grazing return, and the particle falls away."""
    dome = derive.load(MODELS / "particle_dome.toml")
    d = {s.name: v for s, v in dome.defaults.items()}
    g, radius = d["g"], d["R"]
    run = simulate(dome, [0.1, 1.2], [0.0, 0.0], t_end=5.0)
    kinds = [e.kind for e in run.events]
    assert "accumulation" in kinds and kinds[-1] == "liftoff", kinds
    acc = next(e for e in run.events if e.kind == "accumulation")
    lift = run.events[-1]
    c_a = acc.q[1] / radius
    c_l = lift.q[1] / radius
    assert c_l == pytest.approx((float(acc.qd @ acc.qd) / (g * radius) + 2 * c_a) / 3, abs=1e-9)
    assert run.ending.startswith("no further impact")


def _stability(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        code = cli.main(["stability", *args])
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_through_contact(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _stability(capsys, "vibrating_table", "--through-contact", "--release", "0.05", "--t-end", "3")
    assert code == 0, err
    assert "periodic motion of 'vibrating_table' through contact with guard 'table'" in out
    assert "one lift-off every 0.2 (1 period(s) of the time dependence)" in out
    assert "verdict: superstable" in out
    # docs/stability.md shows this run: each line it prints (but the elided ones) is the command's
    readme = (ROOT / "docs" / "stability.md").read_text()
    block = readme.split("$ impactgen stability vibrating_table --through-contact --release 0.05 --t-end 3\n")[1]
    shown = [line for line in block.split("```")[0].splitlines() if line.strip() and line.strip() != "..."]
    assert len(shown) == 3
    for line in shown:
        assert line in out.splitlines(), line


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("tests/models/ball_newton.toml", "--release", "1", "--t-end", "6"), "lifts off 0 time(s)"),
        (("vibrating_table", "--start", "1"), "--through-contact starts from --release"),
        (("vibrating_table", "--release", "0.05,1"), "--release: expected 1 numbers, got 2"),
        (("vibrating_table", "--release", "0.05", "--t-end", "-1"), "--t-end must be a number in (0, 10000]"),
        (("vibrating_table", "--release", "0.05", "--t-end", "nan"), "--t-end must be a number in (0, 10000]"),
    ],
)
def test_cli_through_contact_errors(capsys: pytest.CaptureFixture[str], args: tuple[str, ...], message: str) -> None:
    code, _, err = _stability(capsys, args[0], "--through-contact", *args[1:])
    assert code == 2
    assert message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
