"""derive.derivation: one model's derivation, built once (issue 30 §2).

The specs, the reset laws, the closed-form flow and the rendered files of a model are computed
on first use and kept on its one Derivation; ``impactgen derive`` loads the model once and passes
its derivation on.  (Parameter values are numbers passed at evaluation, not part of the derivation.)
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import derive
import derive.linsolve
import derive.loader
from derive import derivation, specs
from derive.derivation import Derivation
from derive.poincare import FlightEvaluator
from impactgen import cli
from impactgen.runtime import codegen
from tests.paths import TESTS

MODELS = TESTS / "models"
CLOSED = MODELS / "wall_point_mass.toml"  # a ballistic model: closed-form flights
NUMERIC = MODELS / "impact_pendulum.toml"  # a pendulum: numerically integrated flights


def test_one_derivation_per_model_and_its_flow() -> None:
    model = derive.load(CLOSED)
    d = derivation(model)
    assert isinstance(d, Derivation) and derivation(model) is d and derivation(d) is d
    assert d.closed_form and d.flow is not None and d.flow is derivation(model).flow
    assert FlightEvaluator(model).flow is d.flow  # the Python flight map reads the same flow
    assert set(d.resets) == {g.name for g in model.guards}
    assert d.reset(model.guards[0].name) is d.resets[model.guards[0].name]
    assert derive.load(CLOSED) is model  # the same content: the same model, derived once
    derive.loader.forget_loaded()
    assert derivation(derive.load(CLOSED)) is not d  # built afresh: another model, another derivation
    pendulum = derivation(derive.load(NUMERIC))
    assert not pendulum.closed_form and pendulum.flow is None


def test_specs_and_files_are_formed_once(monkeypatch: pytest.MonkeyPatch) -> None:
    # content of its own (a comment), so that no other test of this process has derived it
    model = derive.loads(CLOSED.read_text() + "\n# test_specs_and_files_are_formed_once\n", source=str(CLOSED))
    calls = {"specs": 0, "render": 0}
    real_specs, real_render = specs._model_specs, codegen._render

    def counted_specs(d: Derivation) -> list[specs.FunctionSpec]:
        calls["specs"] += 1
        return real_specs(d)

    def counted_render(d: Derivation) -> dict[str, bytes]:
        calls["render"] += 1
        return real_render(d)

    monkeypatch.setattr(specs, "_model_specs", counted_specs)
    monkeypatch.setattr(codegen, "_render", counted_render)
    first = specs.model_specs(model)
    assert specs.model_specs(model) == first and specs.model_specs(derivation(model)) == first
    files = codegen.render(model)
    assert codegen.render(derivation(model)) == files and len(files) >= 4
    assert calls == {"specs": 1, "render": 1}
    monkeypatch.setattr(derive.linsolve, "RUNTIME_SOLVE_MIN_N", derive.linsolve.RUNTIME_SOLVE_MIN_N + 1)
    assert specs.model_specs(model) == first and calls["specs"] == 2  # a changed setting derives again
    files["x"] = b""  # a caller's copy: the kept files are not changed
    assert "x" not in codegen.render(model)


def test_the_derive_command_loads_the_model_once(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    loads: list[str] = []
    real_load = cli.load

    def counted(name: str) -> derive.ImpactModel:
        loads.append(name)
        return real_load(name)

    monkeypatch.setattr(cli, "load", counted)
    assert cli.main(["derive", str(CLOSED), "--out", str(tmp_path / "out")]) == 0
    assert loads == [str(CLOSED)]
    assert "wrote" in capsys.readouterr().out and (tmp_path / "out" / "manifest.json").is_file()


def test_loading_the_same_content_returns_the_same_model(tmp_path: Path) -> None:
    """derive.loader keeps loaded models by content: the same file, the same model (and its derivation);
    an edited file, a new model."""
    path = tmp_path / "m.toml"
    path.write_text(CLOSED.read_text())
    first = derive.load(path)
    assert derive.load(path) is first and derive.load(str(path)) is first
    assert derive.load(CLOSED) is not first  # another source: messages name the file they came from
    path.write_text(CLOSED.read_text().replace("9.81", "9.8"))
    edited = derive.load(path)
    assert edited is not first and edited.parameter_values != first.parameter_values
    assert derive.load_builtin("wedge_billiard") is derive.load("wedge_billiard")


def test_data_that_is_not_json_is_built_every_time() -> None:
    """A model from data the content key cannot hold (a TOML date) is built afresh each time."""
    import datetime

    data = tomllib.loads(CLOSED.read_text())
    data["description"] = "a point mass"
    first = derive.loader.from_dict(data)
    assert derive.loader.from_dict(data) is first  # JSON-like data: kept
    assert derive.loader._memo_key({"when": datetime.date(2026, 12, 25)}, None) is None
    assert "wall_point_mass" in repr(first) and "Derivation('wall_point_mass'" in repr(derivation(first))


def test_a_ball_resting_on_the_table_is_in_contact_and_lifts_off_in_closed_form() -> None:
    """The vibrating table (a model in the time t) with the ball at rest on it at t0 = 0: the flight is
    persistent contact (zero normal velocity, d2h/dt2 = g > 0), and the hybrid run lifts off when the
    table's acceleration -A omega^2 sin(omega t) reaches -g: t = asin(g / (A omega^2)) / omega."""
    import math

    import numpy as np

    from derive.contact import simulate
    from derive.poincare import CONTACT

    model = derive.load_builtin("vibrating_table")
    values = dict(zip([s.name for s in model.parameters], model.parameter_values, strict=True))
    a, omega, g = values["A"], values["omega"], values["g"]
    p = np.array(model.parameter_values)
    res = FlightEvaluator(model)(np.array([0.0]), np.array([a * omega]), np.zeros(0), p, t0=0.0)
    assert res.status == CONTACT and "d2h/dt2 = 9.81" in res.message
    run = simulate(model, [0.0], [a * omega], t0=0.0, t_end=0.2, p=p)
    assert run.events[0].kind == "liftoff"
    assert run.events[0].t == pytest.approx(math.asin(g / (a * omega**2)) / omega, rel=1e-9)
    assert any(e.kind == "impact" for e in run.events[1:])
