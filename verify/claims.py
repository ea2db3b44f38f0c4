"""Claim records: one paper statement, its verdict and the evidence.

The verdicts (issue 6's vocabulary):

* ``confirmed-symbolic``: the derived expression equals the printed one (SymPy), under the
  reading stated in ``judged['reading']`` where one is needed;
* ``confirmed-numeric``: equal at every sampled state, or a qualitative claim
  that holds in the exact simulation, or (stated in ``judged``) a formula of an
  approximate model that is right at the model's own order, or a claim with
  unstated parameters that holds over the scanned range (where only part of it,
  the evidence says "holds for ... only");
* ``corrected``: true after the typo fix that ``evidence`` states exactly, or (a general statement or a
  criterion, :mod:`verify.rules` rules 7 and 8) true with the restriction or the deciding criterion that
  the claim's :attr:`Claim.general` or :attr:`Claim.criterion` record states;
* ``refuted``: false under every reasonable reading (the readings tried are in ``judged``), with
  the smallest counterexample and, where evident, the correct statement;
* ``not-checkable``: with the reason;
* ``pending``: belongs to a later issue.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

VERDICTS = ("confirmed-symbolic", "confirmed-numeric", "corrected", "refuted", "not-checkable", "pending")

#: The keys of :attr:`Claim.judged` (the rules of :mod:`verify.rules` they answer).
JUDGED_KEYS = ("reading", "order", "range", "direction", "consistency", "typical")

#: What a claim states (:attr:`Claim.kind`), which decides the records :mod:`verify.rules` requires:
#:
#: * ``formula``: a printed equation, expression or identity, checked against the derivation;
#: * ``value``: a printed number (an eigenvalue, a threshold), checked against a computation;
#: * ``behaviour``: a reported behaviour of a figure or a simulation (a refutation needs a
#:   :class:`Search` over every parameter the paper leaves unstated);
#: * ``general``: a statement over a range ("lowering eps enlarges the basin", "for theta < 45 deg");
#:   a :class:`General` record with the paper's own case;
#: * ``criterion``: a condition that decides a consequence ("if X then Y", "X is what makes Y
#:   fail"); a :class:`Criterion` record with both directions.
KINDS = ("formula", "value", "behaviour", "general", "criterion")


@dataclass(frozen=True)
class Parameter:
    """One parameter of a :class:`Search`: its range and the number of values taken in it."""

    name: str
    lo: float
    hi: float
    samples: int
    note: str = ""


@dataclass(frozen=True)
class Search:
    """The search behind a verdict on a reported behaviour (rule 7).

    Attributes:
        behaviour: what was looked for.
        unstated: the parameters the paper leaves unstated (each must be in ``parameters``).
        parameters: every parameter searched, as a product (``product`` sets).
        releases: initial conditions run per parameter set.
        steps: the length of each run (map steps, bounces or impacts).
        found: where the behaviour was found ("" where nowhere in the product).
        geometry: the modelling choice (contact geometry, law) the result depends on, if any.
    """

    behaviour: str
    unstated: tuple[str, ...]
    parameters: tuple[Parameter, ...]
    releases: int
    steps: int
    found: str
    geometry: str = ""

    @property
    def product(self) -> int:
        return math.prod(p.samples for p in self.parameters)


@dataclass(frozen=True)
class General:
    """A general statement's record (rule 8).

    Attributes:
        range: the range the paper considers and the range checked.
        paper_case: the paper's own case (its operating point, initial condition, example); a
            text starting with "none" where the paper gives none (and why).
        included: the paper's own case was among the cases checked.
        holds_at_paper_case: the statement holds there (None where the paper gives no case).
        holds: where the statement holds (the restriction a correction states).
        fails: where it fails, the counterexamples ("" where nowhere).
    """

    range: str
    paper_case: str
    included: bool
    holds_at_paper_case: bool | None
    holds: str
    fails: str


@dataclass(frozen=True)
class Direction:
    """One direction of a criterion's test: the model that could break it and what it gave."""

    model: str
    counterexample: bool
    result: str


@dataclass(frozen=True)
class Criterion:
    """A criterion's record (rule 9): X without Y and Y without X, each with a model.

    Attributes:
        condition: X, the criterion the paper names.
        consequence: Y, what it is said to decide.
        x_without_y: a model with X and the result (a counterexample where Y fails).
        y_without_x: a model with Y and not X and the result (a counterexample where Y holds).
        deciding: the criterion that does decide ("" where the paper's does, or none can be stated).
        proof: how ``deciding`` is proven.
    """

    condition: str
    consequence: str
    x_without_y: Direction
    y_without_x: Direction
    deciding: str = ""
    proof: str = ""


@dataclass(frozen=True)
class Orbit:
    """A periodic orbit a claim reports (rule 11).

    Attributes:
        name: which orbit.
        family_dimension: the dimension of the family of periodic orbits it lies on (0: isolated);
            a conserved quantity or a free parameter of the family gives multipliers on the unit circle.
        moduli: the moduli of its multipliers (on the section the claim uses).
        stability: "attracting" (every multiplier inside the unit circle, isolated), "neutral"
            (on the unit circle along the family or the conserved quantity, none outside) or "unstable"
            (a multiplier outside, or a defective one on the unit circle).
        defective: a multiplier on the unit circle has fewer eigenvectors than its multiplicity (a Jordan
            block: perturbations drift linearly, not exponentially).
    """

    name: str
    family_dimension: int
    moduli: tuple[float, ...]
    stability: str
    defective: bool = False


@dataclass(frozen=True)
class Check:
    """A cross-check behind a verdict (a grid, an agreement, a set of simulations) and its cases (rule 10).

    ``cases`` = 0 is a check that did not run: ``reason`` says why, and the claim fails the rules."""

    name: str
    cases: int
    agreeing: int
    reason: str = ""


@dataclass(frozen=True)
class Claim:
    """A checked claim of one of the papers.

    Attributes:
        id: stable identifier, e.g. ``paper2.eq4.flight_F1``.
        paper: ``paper1`` or ``paper2``.
        where: equation, section or figure.
        statement: what the paper says, in words or its formula.
        verdict: one of :data:`VERDICTS`.
        evidence: how it was checked; for corrections and refutations, exactly what is wrong.
        derived: the derived expression in SymPy string syntax, if there is one.
        extra: further machine-readable results (e.g. ``epsilon_interval``), merged into the record.
        judged: how the verdict follows the rules of :mod:`verify.rules`, keyed by
            :data:`JUDGED_KEYS`: ``reading`` (the reading of the printed formula under
            which it was judged, and the readings tried), ``order`` (the approximate
            model's order, and at which order the printed formula and the alternative
            agree and differ), ``range`` (the unstated parameters scanned and where the
            claim holds), ``direction`` (a condition checked as stated, its converse
            separately), ``consistency`` (the other claims on the same formula),
            ``typical`` (median values beside the worst case).  Emitted as ``judged``
            in :meth:`as_dict` when not empty.
        kind: what the claim states, one of :data:`KINDS` ("" = not declared, which the rules
            reject: tests/verify/test_rules.py).
        search: the search over the unstated parameters (a verdict on a reported behaviour).
        general: the range and the paper's own case (a general statement).
        criterion: both directions of a criterion, each with a model.
        orbits: the periodic orbits the claim reports, with their family's dimension.
        checks: the cross-checks behind the verdict and how many cases each ran on.
        The last six are emitted as ``rules`` in :meth:`as_dict` (:meth:`rules_record`).
    """

    id: str
    paper: str
    where: str
    statement: str
    verdict: str
    evidence: str
    derived: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    judged: dict[str, str] = field(default_factory=dict)
    kind: str = ""
    search: Search | None = None
    general: General | None = None
    criterion: Criterion | None = None
    orbits: tuple[Orbit, ...] = ()
    checks: tuple[Check, ...] = ()

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"claim {self.id}: unknown verdict {self.verdict!r}")
        if self.kind and self.kind not in KINDS:
            raise ValueError(f"claim {self.id}: unknown kind {self.kind!r}")
        unknown = set(self.judged) - set(JUDGED_KEYS)
        if unknown:
            raise ValueError(f"claim {self.id}: unknown judged keys {sorted(unknown)}")

    def as_dict(self) -> dict[str, Any]:
        """The record as plain data (for report.json)."""
        out: dict[str, Any] = {
            "id": self.id,
            "paper": self.paper,
            "where": self.where,
            "statement": self.statement,
            "verdict": self.verdict,
            "evidence": self.evidence,
            "derived": self.derived,
        }
        out.update(self.extra)
        merged = self.judged_record
        if merged:
            out["judged"] = merged
        rules = self.rules_record
        if rules:
            out["rules"] = rules
        return out

    @property
    def kind_declared(self) -> bool:
        """Whether the claim says what it states (one of :data:`KINDS`)."""
        return self.kind in KINDS

    @property
    def rules_record(self) -> dict[str, Any]:
        """The kind and the structured records (report.json's ``rules``, as JSON reads it back: tuples as
        lists); empty where none is declared."""
        out: dict[str, Any] = {}
        if self.kind:
            out["kind"] = self.kind
        if self.search is not None:
            out["search"] = {**asdict(self.search), "product": self.search.product}
        if self.general is not None:
            out["general"] = asdict(self.general)
        if self.criterion is not None:
            out["criterion"] = asdict(self.criterion)
        if self.orbits:
            out["orbits"] = [asdict(o) for o in self.orbits]
        if self.checks:
            out["checks"] = [asdict(c) for c in self.checks]
        return _plain(out)

    @property
    def judged_record(self) -> dict[str, Any]:
        """:attr:`judged`, merged over an ``extra["judged"]`` record (claims may carry either)."""
        return {**self.extra.get("judged", {}), **self.judged}


def _plain(value: Any) -> Any:
    """``value`` with every tuple a list (what report.json reads back), recursively."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value
