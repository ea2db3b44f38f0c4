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

from dataclasses import asdict, dataclass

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
    """

    id: str
    paper: str
    where: str
    statement: str
    verdict: str
    evidence: str
    derived: str = ""

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"claim {self.id}: unknown verdict {self.verdict!r}")

    def as_dict(self) -> dict[str, str]:
        """The record as plain data (for report.json)."""
        return asdict(self)
