"""The rules every verdict of the verification report is judged by (issue 13).

:data:`RULES` is markdown for the top of ``generated/verification/REPORT.md``;
each rule names the :attr:`verify.claims.Claim.judged` key that records how a
claim followed it (checked by ``tests/verify/test_verify.py``).
"""

from __future__ import annotations

RULES = """\
## How the verdicts are judged

1. **Strongest reading first** (`judged.reading`). Before a printed formula is refuted or
   corrected, the reading under which it holds exactly is looked for: where the impact point
   lies, which frame and sign convention, what a symbol stands for. The evidence states the
   reading used. A formula is refuted only when no reasonable reading holds, and then the
   readings tried are listed; `corrected` means true after a stated typo fix (a symbol read
   as another), and names the exact corrected term.
2. **Order of approximation** (`judged.order`). A formula that belongs to an approximate model
   is judged against that model's own order. A difference smaller than the error the model
   already accepts is not a refutation; the evidence says at which order the printed formula
   and the alternative agree and at which they differ. Such a formula is wrong only if it is
   wrong at the model's own order.
3. **Parameters the paper does not give** (`judged.range`). A claim about a figure or a
   simulation whose parameters, initial conditions or constants the paper leaves open is
   judged over those unknowns, not at one default: the plausible ranges are scanned (and
   stated), and the verdict says whether the claim holds somewhere ("holds for ... only"),
   everywhere or nowhere. A refutation needs the claim to fail across the plausible range.
4. **Both directions** (`judged.direction`). A stated condition "if A then B" is checked as
   stated, with a counterexample to the statement itself; a counterexample to its converse
   ("if not A then not B") is reported as such and does not refute the statement.
5. **Consistency** (`judged.consistency`). Two claims of the report may not judge the same
   formula in contradictory ways (for example one calling a map exact for a model while
   another refutes the rule it is built from); claims that share a formula name each other.
6. **Counterexamples and typical values** (`judged.typical`). Every refuted and corrected
   verdict names the smallest counterexample or the exact corrected term, and its evidence
   quotes typical values (medians) beside worst cases where there are many samples.
"""
