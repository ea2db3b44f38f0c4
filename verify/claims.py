"""Claim records: one paper statement, its verdict and the evidence.

The verdicts (issue 6's vocabulary):

* ``confirmed-symbolic``: the derived expression equals the printed one (SymPy);
* ``confirmed-numeric``: equal at every sampled state, or a qualitative claim
  that holds in the exact simulation;
* ``corrected``: true after the typo fix that ``evidence`` states exactly;
* ``refuted``: false, with a counterexample and, where evident, the correct statement;
* ``not-checkable``: with the reason;
* ``pending``: belongs to a later issue.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

VERDICTS = ("confirmed-symbolic", "confirmed-numeric", "corrected", "refuted", "not-checkable", "pending")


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
    """

    id: str
    paper: str
    where: str
    statement: str
    verdict: str
    evidence: str
    derived: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"claim {self.id}: unknown verdict {self.verdict!r}")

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
        return out
