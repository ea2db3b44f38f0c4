"""``impactgen new NAME`` (issue 17 §3): a commented model file that loads, to start a model from.

The template is a ball bouncing on a floor with Newton's law (the smallest model with every
required key), with each key explained and the optional ones (controls, forces, damping,
constraint forms, a guard condition, a position map, the time t) shown commented out. The file
is written only where nothing exists yet: impactgen never overwrites a file it did not write.
"""

from __future__ import annotations

import os
from pathlib import Path

from derive.errors import ModelError
from derive.expr import check_identifier

TEMPLATE = """\
# {name}: an impactgen model file (README, "Model files", has every key and its rules).
# Try:  impactgen show {file}        the mechanics, the guard and its reset law
#       impactgen simulate {file} --release 1 --out run --plot run.png
#       impactgen derive {file} --out gen && impactgen build gen
name = "{name}"
description = "a ball of radius r bouncing on a floor (Newton's law, restitution e)"

# The generalised coordinates q; their velocities are named q_dot (here y_dot).
coordinates = ["y"]

# The Lagrangian L = T - V in q, q_dot and the parameters (natural: no terms linear in the
# velocities). Expressions use + - * / **, numbers, the parameters and sin, cos, exp, sqrt, ...
lagrangian = "m/2*y_dot**2 - m*g*y"

# Optional, in flight: generalised forces (actuator inputs, drag) and Rayleigh damping.
# [forces]
# y = "-k*y_dot"
# dissipation = "c/2*y_dot**2"          # (a top-level key, before the tables)

# Optional: controls (u, held over a flight, read by guards and constraint forms).
# controls = ["u"]

# Parameters with their default values (every symbol that is not a coordinate, a velocity or a control).
[parameters]
m = 1.0
g = 9.81
r = 0.1
e = 0.8

# A guard h(q) = 0: impacts happen when h reaches 0 from the admissible side h < 0 (here the floor
# under a ball of radius r: y >= r). The law: "newton" (restitution e on the normal velocity),
# or the energy laws of paper 1 (no "law" key: elastic; constraint forms for rough contacts).
[[guards]]
name = "floor"
h = "r - y"
law = "newton"
restitution = "e"
# when = "..."                          # a guard condition: an impact only where it is > 0
# [guards.position_map]                 # relabelling at impact (a walker's leg swap)
"""


def write_template(name: str, out: str | os.PathLike[str] | None = None) -> Path:
    """Write the template for model ``name`` to ``out`` (default ``NAME.toml`` in the working
    directory) and return the path.

    Raises:
        ModelError: ``name`` is not an identifier, or the file exists (it is never overwritten).
    """
    why = check_identifier(name)
    if why:
        raise ModelError(f"impactgen new: the model name {name!r} {why}")
    path = Path(out) if out is not None else Path(f"{name}.toml")
    if path.suffix != ".toml":
        raise ModelError(f"impactgen new: the model file must end in .toml, got {str(path)!r}")
    text = TEMPLATE.format(name=name, file=path.name)
    try:
        with open(path, "x", encoding="utf-8") as f:  # "x": never over an existing file
            f.write(text)
    except FileExistsError:
        raise ModelError(
            f"impactgen new: {path} exists; impactgen does not overwrite it (choose another name or --out)"
        ) from None
    except OSError as exc:
        raise ModelError(f"impactgen new: cannot write {path}: {exc.strerror}") from None
    return path
