"""One model's derivation, built once (issue 30 §2).

A model's derived quantities are reached through its one :class:`Derivation`
(:func:`derivation`): the mechanics (mass matrix M(q), bias, accelerations; paper 1 eqs. (1)-(2)),
the flow (closed form when ballistic, :class:`derive.flight.ClosedFormFlow`; else numerical), the
reset law of every guard (Weierstrass–Erdmann, paper 1 eqs. (4), (5), (9), (10);
:func:`derive.impact.derive_reset`), and whatever the modules above derive from them and keep on
the same object through :meth:`Derivation.memo` (the function specs of :mod:`derive.specs`, the
Python flight maps of :mod:`derive.poincare`).  Each quantity is computed on first use and kept,
so that ``impactgen derive``, the code generator, the analyses and the verification all read the
same derivation instead of deriving again.

A model is immutable once validated, and its parameters stay symbols in every derived
quantity (their values are passed at evaluation), so one derivation serves every parameter value.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property
from typing import Any, TypeVar

from derive.flight import ClosedFormFlow, closed_form_flow, polynomial_guard_times
from derive.impact import Kind, ResetLaw, derivation_settings, derive_reset
from derive.mechanics import Mechanics
from derive.model import ImpactModel
from derive.polyroots import MAX_POLY_DEGREE

T = TypeVar("T")


class Derivation:
    """The derived quantities of one model, each computed on first use and kept.

    Do not construct it directly: :func:`derivation` returns the model's one instance."""

    def __init__(self, model: ImpactModel) -> None:
        self.model = model
        self._memo: dict[tuple[object, ...], Any] = {}

    def __repr__(self) -> str:
        return f"Derivation({self.model.name!r}, kept={sorted({str(k[0]) for k in self._memo})})"

    @property
    def mechanics(self) -> Mechanics:
        """M(q), the bias and the accelerations of the flight (kept by the model)."""
        return self.model.mechanics

    @cached_property
    def closed_form(self) -> bool:
        """Whether the flights are closed-form: a polynomial flow whose guards are polynomials in
        the flight time of degree at most ``MAX_POLY_DEGREE``, in a model that reads no time t and
        has no guard condition (those fly numerically: their functions read the clock, or their
        event loop passes over crossings where the condition fails)."""
        model = self.model
        return (
            model.time is None
            and all(g.when is None for g in model.guards)
            and polynomial_guard_times(model, max_degree=MAX_POLY_DEGREE)
        )

    @property
    def flow(self) -> ClosedFormFlow | None:
        """The closed-form flow (None when the flights are numerical, :attr:`closed_form`)."""
        return closed_form_flow(self.model) if self.closed_form else None

    def reset(self, guard: str, kind: Kind | None = None) -> ResetLaw:
        """The reset law of ``guard`` (:func:`derive.impact.derive_reset`, which keeps it per model)."""
        return derive_reset(self.model, guard, kind)

    @property
    def resets(self) -> dict[str, ResetLaw]:
        """The default reset law of every guard, in the model file's order (each kept by
        :func:`derive.impact.derive_reset`)."""
        return {g.name: self.reset(g.name) for g in self.model.guards}

    def memo(self, key: str, compute: Callable[[], T]) -> T:
        """``compute()`` on the first call with ``key``, the kept result afterwards (a failure is
        not kept: it raises again).  For the quantities of modules above this one.  The derivation's
        size settings (:func:`derive.impact.derivation_settings`) are part of the key, so that a
        changed setting derives again."""
        full = (key, *derivation_settings())
        if full not in self._memo:
            self._memo[full] = compute()
        value: T = self._memo[full]
        return value


def derivation(model: ImpactModel | Derivation) -> Derivation:
    """The one :class:`Derivation` of ``model`` (a Derivation is returned as it is)."""
    if isinstance(model, Derivation):
        return model
    kept = model.__dict__.get("_derivation")
    if kept is None:
        kept = model.__dict__["_derivation"] = Derivation(model)
    assert isinstance(kept, Derivation)
    return kept
