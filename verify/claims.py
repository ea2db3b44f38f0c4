"""Claim records: one paper statement, its verdict and the evidence.

The verdicts (issue 6's vocabulary):

* ``confirmed-symbolic``: the derived expression equals the printed one (SymPy), under the
  reading stated in ``judged['reading']`` where one is needed;
* ``confirmed-numeric``: equal at every sampled state, or a qualitative claim
  that holds in the exact simulation, or (stated in ``judged``) a formula of an
  approximate model that is right at the model's own order, or a claim with
  unstated parameters that holds over the scanned range (where only part of it,
  the evidence says "holds for ... only");
* ``corrected``: true after the typo fix that ``evidence`` states exactly;
* ``refuted``: false under every reasonable reading (the readings tried are in ``judged``), with
  the smallest counterexample and, where evident, the correct statement;
* ``not-checkable``: with the reason;
* ``pending``: belongs to a later issue.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

VERDICTS = ("confirmed-symbolic", "confirmed-numeric", "corrected", "refuted", "not-checkable", "pending")

#: The keys of :attr:`Claim.judged` (the rules of :mod:`verify.rules` they answer).
JUDGED_KEYS = ("reading", "order", "range", "direction", "consistency", "typical")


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

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"claim {self.id}: unknown verdict {self.verdict!r}")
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
        return out

    @property
    def judged_record(self) -> dict[str, Any]:
        """:attr:`judged`, merged over an ``extra["judged"]`` record (claims may carry either)."""
        return {**self.extra.get("judged", {}), **self.judged}
