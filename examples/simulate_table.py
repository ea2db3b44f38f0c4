"""A Python session with impactgen (README, "Your first model"): the ball on the vibrating table.

Derive, simulate through the chattering and the contact phases, look at the run, and ask for the
multipliers of the motion through contact:

    .venv/bin/python examples/simulate_table.py [OUT_DIR]

writes OUT_DIR/run (the samples and events) and OUT_DIR/table.png (default OUT_DIR: build/example).
tests/project/test_examples.py runs it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import derive
from derive.contact import contact_orbit
from derive.impact import derive_reset
from impactgen.analysis.simulate import simulate


def main(out: Path) -> None:
    model = derive.load_builtin("vibrating_table")
    print(model)
    print("reset law: y_dot+ =", derive_reset(model, "table").qd_plus[0])
    run = simulate(model, release=[0.05], impacts=200, t_max=1.0, through_contact=True)
    kinds = [e["kind"] for e in run.events]
    print(
        f"{kinds.count('impact')} impacts, {kinds.count('accumulation')} accumulations, {kinds.count('liftoff')} lift-offs"
    )
    print("ending:", run.ending.kind, "-", run.ending.message)
    run.write(out / "run")
    run.plot(out / "table.png")
    orbit = contact_orbit(model, [0.05], [0.0], t_end=3.0)
    print(f"cycle {orbit.cycle:.6g} s through contact; |multipliers| = {[f'{abs(m):.1e}' for m in orbit.multipliers]}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("build/example"))
