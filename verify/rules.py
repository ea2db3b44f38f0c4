"""The rules every verdict of the verification report is judged by (issues 13 and 32).

:data:`RULES` is markdown for the top of ``generated/verification/REPORT.md``; rules 1-6 name
the :attr:`verify.claims.Claim.judged` key that records how a claim followed them (checked by
``tests/verify/test_verify.py``), rules 7-12 the structured records of :mod:`verify.claims`
(:class:`~verify.claims.Search`, :class:`~verify.claims.General`, :class:`~verify.claims.Criterion`,
:class:`~verify.claims.Check`, :class:`~verify.claims.Orbit`), which :func:`violations` checks
mechanically for every claim (``tests/verify/test_rules.py``).  They apply to both papers alike:
paper 1 (Clark and Kassabova, Remark 1, eqs. (4)-(9), Figs. 3-6) and paper 2 (Sepulchre and
Gerard, eqs. (4)-(16), §V's law (15) and Fig. 4).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any, Protocol


class Claim(Protocol):
    """What the rules read of a :class:`verify.claims.Claim` (the two modules are independent siblings of
    the verify layers, pyproject.toml: the rules see a claim by its attributes, read-only)."""

    @property
    def id(self) -> str: ...
    @property
    def verdict(self) -> str: ...
    @property
    def evidence(self) -> str: ...
    @property
    def kind(self) -> str: ...
    @property
    def search(self) -> Any: ...
    @property
    def general(self) -> Any: ...
    @property
    def criterion(self) -> Any: ...
    @property
    def orbits(self) -> tuple[Any, ...]: ...
    @property
    def checks(self) -> tuple[Any, ...]: ...
    @property
    def judged_record(self) -> dict[str, Any]: ...
    @property
    def kind_declared(self) -> bool: ...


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
   stated), and the verdict says where the claim holds. A refutation of a reported behaviour
   follows rule 7.
4. **Both directions** (`judged.direction`). A stated condition is checked in both directions,
   each with a model that could break it (rule 9).
5. **Consistency** (`judged.consistency`). Two claims of the report may not judge the same
   formula in contradictory ways (for example one calling a map exact for a model while
   another refutes the rule it is built from); claims that share a formula name each other.
6. **Counterexamples and typical values** (`judged.typical`). Every refuted and corrected
   verdict names the smallest counterexample or the exact corrected term, and its evidence
   quotes typical values (medians) beside worst cases where there are many samples.
7. **A refutation of a reported behaviour searches every unstated parameter** (`rules.search`).
   A figure's or a simulation's behaviour is refuted only after a search over every parameter
   the paper leaves unstated, as a product (for Fig. 6: curvature, radius, inertia and release
   point, with the default disk at every curvature), with many releases and long runs, not a
   handful of sets. Where the behaviour is found the verdict says where, and it is not a
   refutation; where it depends on the modelling choice (the geometry) the verdict says which.
8. **A general claim includes the paper's own case** (`rules.general`). A general statement is
   confirmed only when it holds over the range the paper considers, the paper's own case
   (its operating point, its initial condition) included. A counterexample at the paper's own
   case makes the claim refuted, or corrected with the restriction (where it holds) stated.
9. **A criterion is tested in both directions** (`rules.criterion`). A claim that names a
   criterion ("if X then Y", "X is what makes Y fail") is judged with a model of X without Y
   and a model of Y without X. A counterexample in either direction shows that the criterion
   is wrong: the verdict is corrected with the criterion that does decide, proven, or refuted
   where none can be stated.
10. **Nothing passes on zero cases** (`rules.checks`, the agreement rows). An agreement row, a
    grid cross-check or any other check that ran on zero cases is reported as not run, with the
    reason, and it fails the report's own test.
11. **Neutral orbits are neutral** (`rules.orbits`). An orbit on a family of periodic orbits
    (multipliers on the unit circle because of a conserved quantity or the family's parameter)
    is reported as neutral, with the family's dimension, never as a steady state that attracts.
12. **Ranges, not sampled values, and computed numbers**. A verdict says what range was
    searched ("the spiral appears for R in [...] at unit drop height"), not "only at" a sampled
    value. Every number in the README, the documentation and the report comes from a
    computation in the repository or is marked as transcribed, with the source named.
"""

#: Rule 7: the least product of parameter sets, releases per set and steps per run of a search
#: behind a refutation ("many releases and long runs, not a handful of sets").
MIN_PRODUCT = 24
MIN_RELEASES = 10
MIN_STEPS = 100
#: Rule 11: a multiplier this close to the unit circle counts as on it.
UNIT_TOL = 1e-6
#: Rule 12: "only at/for NAME = number" (a sampled value given as the claim's whole scope).
ONLY_AT = re.compile(r"\bonly (?:at|for) [A-Za-z_][A-Za-z_0-9]* ?(?:=|~|about) ?[-+]?\d")

Rule = Callable[[Claim], list[str]]


def _text(c: Claim) -> str:
    return " ".join([c.evidence, *(str(v) for v in c.judged_record.values())])


def kind_declared(c: Claim) -> list[str]:
    """Every claim says what it states (:data:`verify.claims.KINDS`)."""
    return [] if c.kind_declared else ["no kind declared (one of verify.claims.KINDS)"]


def search_covers_unstated(c: Claim) -> list[str]:
    """Rule 7: a refuted behaviour carries a search over a product of every unstated parameter, with
    many releases and long runs; where the behaviour was found, the verdict is not a refutation and
    the evidence says where."""
    s = c.search
    if c.kind != "behaviour" or (c.verdict != "refuted" and s is None):
        return []
    if s is None:
        return ["a refuted behaviour carries no search record"]
    out: list[str] = []
    names = {p.name for p in s.parameters}
    if not s.unstated:
        out.append("the search names no unstated parameter")
    out += [f"unstated parameter {u!r} is not searched" for u in s.unstated if u not in names]
    out += [
        f"parameter {p.name!r} is one value, not a range ({p.samples} samples in [{p.lo}, {p.hi}])"
        for p in s.parameters
        if p.name in s.unstated and (p.samples < 2 or not p.lo < p.hi)
    ]
    if c.verdict == "refuted":
        if s.product < MIN_PRODUCT:
            out.append(f"{s.product} parameter sets (at least {MIN_PRODUCT})")
        if s.releases < MIN_RELEASES:
            out.append(f"{s.releases} releases per set (at least {MIN_RELEASES})")
        if s.steps < MIN_STEPS:
            out.append(f"runs of {s.steps} steps (at least {MIN_STEPS})")
        if s.found:
            out.append(f"refuted although the behaviour was found ({s.found})")
    if s.found and s.found not in c.evidence:
        out.append("the evidence does not say where the behaviour was found")
    if s.geometry and s.geometry not in c.evidence:
        out.append("the evidence does not name the modelling choice the result depends on")
    return out


def general_includes_paper_case(c: Claim) -> list[str]:
    """Rule 8: a general statement records the paper's own case; confirmed only when it holds there and
    nowhere fails; a failure at the paper's case is a refutation or a correction with the restriction."""
    g = c.general
    if c.kind != "general":
        return []
    if g is None:
        return ["a general statement carries no general record"]
    out: list[str] = []
    if not g.paper_case:
        out.append("the paper's own case is not stated")
    no_case = g.paper_case.lower().startswith("none")
    if not no_case and not g.included:
        out.append("the paper's own case was not checked")
    if no_case and g.holds_at_paper_case is not None:
        out.append("a result at a paper case the paper does not give")
    if c.verdict.startswith("confirmed"):
        if g.fails:
            out.append(f"confirmed although it fails ({g.fails})")
        if not no_case and g.holds_at_paper_case is not True:
            out.append("confirmed without holding at the paper's own case")
    if g.included and g.holds_at_paper_case is False and c.verdict not in ("refuted", "corrected"):
        out.append("fails at the paper's own case but is not refuted or corrected")
    if c.verdict == "corrected" and (not g.holds or g.holds not in c.evidence):
        out.append("a correction that does not state the restriction (where it holds) in the evidence")
    return out


def criterion_both_directions(c: Claim) -> list[str]:
    """Rule 9: a criterion records X without Y and Y without X, each with a model; a counterexample
    in either direction means corrected (with the deciding criterion and its proof) or refuted."""
    k = c.criterion
    if c.kind != "criterion":
        return []
    if k is None:
        return ["a criterion carries no criterion record"]
    out: list[str] = []
    for name, d in (("X without Y", k.x_without_y), ("Y without X", k.y_without_x)):
        if not d.model:
            out.append(f"direction {name} names no model")
        if not d.result:
            out.append(f"direction {name} states no result")
    broken = k.x_without_y.counterexample or k.y_without_x.counterexample
    if broken and c.verdict not in ("corrected", "refuted"):
        out.append("a counterexample to the criterion, yet the verdict is " + c.verdict)
    if c.verdict == "corrected" and broken and (not k.deciding or not k.proof):
        out.append("corrected without the criterion that decides, proven")
    if k.deciding and k.deciding not in c.evidence:
        out.append("the evidence does not state the deciding criterion")
    return out


def checks_ran(c: Claim) -> list[str]:
    """Rule 10: every cross-check ran on at least one case; one that did not is reported as not run
    (with the reason) and fails."""
    out: list[str] = []
    for k in c.checks:
        if k.cases <= 0:
            out.append(f"check {k.name!r} not run ({k.reason or 'no reason given'})")
        elif not 0 <= k.agreeing <= k.cases:
            out.append(f"check {k.name!r}: {k.agreeing} agreeing of {k.cases}")
        elif c.verdict.startswith("confirmed") and k.agreeing < k.cases:
            out.append(f"confirmed although check {k.name!r} agrees at {k.agreeing}/{k.cases}")
    return out


def orbits_neutral(c: Claim) -> list[str]:
    """Rule 11: an orbit on a family is neutral (never attracting), with the family's dimension in the
    evidence; an attracting orbit is isolated with every multiplier inside the unit circle."""
    out: list[str] = []
    for o in c.orbits:
        on_circle = [m for m in o.moduli if abs(m - 1.0) <= UNIT_TOL]
        outside = [m for m in o.moduli if m > 1.0 + UNIT_TOL]
        if o.stability not in ("attracting", "neutral", "unstable"):
            out.append(f"orbit {o.name!r}: unknown stability {o.stability!r}")
        if o.family_dimension > 0 and o.stability == "attracting":
            out.append(f"orbit {o.name!r} on a {o.family_dimension}-dimensional family reported as attracting")
        if o.stability == "attracting" and (on_circle or outside):
            out.append(f"orbit {o.name!r} reported as attracting with multipliers of modulus {list(o.moduli)}")
        if o.stability == "neutral":
            if outside or not on_circle:
                out.append(f"orbit {o.name!r} reported as neutral with multipliers of modulus {list(o.moduli)}")
            if o.family_dimension <= 0:
                out.append(f"neutral orbit {o.name!r} without the family's dimension")
            elif "neutral" not in c.evidence:
                out.append(f"the evidence does not call orbit {o.name!r} neutral")
        if o.stability == "unstable" and not outside and not (o.defective and on_circle):
            out.append(f"orbit {o.name!r} reported as unstable with no multiplier outside the unit circle")
        if o.family_dimension > 0 and f"{o.family_dimension}-dimensional" not in c.evidence:
            out.append(f"the evidence does not give the dimension of orbit {o.name!r}'s family")
    return out


def refutation_states_counterexample(c: Claim) -> list[str]:
    """Rules 6-8: a refutation names its counterexample (or where the statement fails)."""
    if c.verdict != "refuted":
        return []
    g = c.general
    if "counterexample" in _text(c).lower() or " fails" in _text(c) or (g is not None and g.fails):
        return []
    return ["a refutation that names no counterexample"]


def ranges_not_values(c: Claim) -> list[str]:
    """Rule 12: no "only at NAME = value" scope."""
    return [f"'{m.group(0)}...': say the range searched" for m in ONLY_AT.finditer(_text(c))]


#: The mechanical rules, in the order of :data:`RULES` they check.
CHECKS: tuple[Rule, ...] = (
    kind_declared,
    search_covers_unstated,
    general_includes_paper_case,
    criterion_both_directions,
    checks_ran,
    orbits_neutral,
    refutation_states_counterexample,
    ranges_not_values,
)


def violations(c: Claim) -> list[str]:
    """Every rule :data:`CHECKS` finds broken by ``c`` (empty: the claim follows the rules)."""
    return [f"{c.id}: {v}" for rule in CHECKS for v in rule(c)]
