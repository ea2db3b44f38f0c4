"""Zeno runs and persistent contact (issue 16 §4, derive/contact.py), against closed forms: the
contact force of a ball riding the vibrating table, m (g - A omega^2 sin(omega t)); its lift-off
where the table's acceleration falls below -g, sin(omega t) = 1 / Gamma; the accumulation time of a
ball on a fixed floor, t_inf = t_1 + (2 v_1 / g) e / (1 - e); and the complete-chattering motion on
the vibrating table between Gamma = 1 and the period-one threshold (the ball chatters to rest
on the table, rides it, and lifts off at the same phase every period)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import derive
from derive.contact import ContactMode, accumulation_state, simulate
from tests.paths import TESTS

TABLE = derive.load_builtin("vibrating_table")
P = {s.name: v for s, v in TABLE.defaults.items()}
OMEGA, AMP, G = P["omega"], P["A"], P["g"]
PERIOD = 2 * math.pi / OMEGA


def _with(**values: float) -> list[float]:
    p = dict(P, **values)
    return [p[s.name] for s in TABLE.parameters]


def _on_table(t: float, amp: float = AMP) -> tuple[list[float], list[float]]:
    return [amp * math.sin(OMEGA * t)], [amp * OMEGA * math.cos(OMEGA * t)]


def test_the_contact_force_riding_the_table() -> None:
    mode = ContactMode(TABLE, "table")
    for t in np.linspace(0.0, PERIOD, 11):
        q, qd = _on_table(float(t))
        want = P["m"] * (G - AMP * OMEGA**2 * math.sin(OMEGA * t))
        assert mode.force(np.array(q), np.array(qd), np.zeros(0), np.array(TABLE.parameter_values), float(t)) == (
            pytest.approx(want, rel=1e-12, abs=1e-12)
        )


def test_liftoff_where_the_table_decelerates_faster_than_gravity() -> None:
    """From the table's lowest point (t0 = -T/4) the ball rides until sin(omega t) = 1 / Gamma, and
    leaves with the table's position and velocity there."""
    gamma = AMP * OMEGA**2 / G
    t0 = -PERIOD / 4
    q, qd = _on_table(t0)
    res = ContactMode(TABLE, "table")(q, qd, [], TABLE.parameter_values, t0=t0)
    assert res.status == "liftoff" and res.force > 0
    t_lift = math.asin(1 / gamma) / OMEGA
    assert t0 + res.t == pytest.approx(t_lift, abs=1e-12)
    want_q, want_qd = _on_table(t_lift)
    np.testing.assert_allclose(np.concatenate([res.q, res.qd]), want_q + want_qd, atol=1e-11)


def test_no_liftoff_on_a_gentle_table() -> None:
    """Gamma < 1: the table never pulls away faster than gravity; the contact persists."""
    amp = 0.8 * G / OMEGA**2
    q, qd = _on_table(0.0, amp)
    mode = ContactMode(TABLE, "table", t_max=3 * PERIOD)
    res = mode(q, qd, [], _with(A=amp), t0=0.0)
    assert res.status == "no liftoff" and res.t == pytest.approx(3 * PERIOD)
    # a state leaving the guard (the table decelerating faster than gravity) is not in contact
    q, qd = _on_table(PERIOD / 4)
    assert mode(q, qd, [], TABLE.parameter_values, t0=PERIOD / 4).status == "not in contact"


def test_zeno_accumulation_on_a_fixed_floor() -> None:
    """The Newton ball dropped from y = 1: its impacts accumulate at the closed-form time, where it
    comes to rest on the floor and stays (the contact force is m g)."""
    model = derive.load(TESTS / "models" / "ball_newton.toml")
    p = {s.name: v for s, v in model.defaults.items()}
    g, e, r = p["g"], p["e"], p["r"]
    run = simulate(model, [1.0], [0.0], t_end=5.0)
    t1 = math.sqrt(2 * (1.0 - r) / g)
    v1 = g * t1
    (t_acc,) = run.times("accumulation")
    assert t_acc == pytest.approx(t1 + (2 * v1 / g) * e / (1 - e), rel=1e-9)
    acc = next(ev for ev in run.events if ev.kind == "accumulation")
    assert acc.q[0] == pytest.approx(r, abs=1e-12) and acc.qd[0] == pytest.approx(0.0, abs=1e-12)
    impacts = run.times("impact")
    gaps = np.diff([0.0, *impacts])[1:]
    np.testing.assert_allclose(gaps[1:] / gaps[:-1], e, rtol=1e-8)  # the geometric series
    assert run.ending.startswith("time budget: in persistent contact with guard 'floor'")
    assert run.t == pytest.approx(5.0)


def test_accumulation_state_is_aitkens_limit() -> None:
    r = 0.6
    xs = [np.array([2.0 + 3.0 * r**k, -1.0 + r**k]) for k in range(6)]
    np.testing.assert_allclose(accumulation_state(xs, r), [2.0, -1.0], atol=1e-13)


def test_complete_chattering_on_the_vibrating_table() -> None:
    """1 < Gamma < Gamma_1 = pi (1 - e) / (1 + e): no period-one orbit; released from 5 cm the ball
    chatters to rest on the table, rides it, and lifts off at sin(omega t) = 1 / Gamma, every period
    the same way (a periodic motion through the contact mode)."""
    e = P["e"]
    gamma = 1.03
    assert 1.0 < gamma < math.pi * (1 - e) / (1 + e)
    amp = gamma * G / OMEGA**2
    run = simulate(TABLE, [0.05], [0.0], t_end=1.5, p=_with(A=amp))
    lifts = run.times("liftoff")
    assert len(lifts) >= 5 and len(run.times("accumulation")) >= len(lifts)
    phase = math.asin(1 / gamma) / OMEGA
    for t in lifts:
        assert t - PERIOD * math.floor(t / PERIOD) == pytest.approx(phase, abs=1e-9)
    np.testing.assert_allclose(np.diff(lifts[1:]), PERIOD, atol=1e-9)  # locked to the table
    for ev in run.events:
        if ev.kind != "impact":
            want_q, _ = _on_table(ev.t, amp)
            assert ev.q[0] == pytest.approx(want_q[0], abs=1e-9)  # on the table
