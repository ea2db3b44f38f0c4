"""Model zoo: models built in Python, shared by tests, benchmarks and examples.

The built-in TOML models (``derive/models``) are the paper's systems; the
functions here build families of models of any size, the way PyDy's
``pydy/models.py`` does, to exercise the Python API and to benchmark
derivation on larger systems.
"""

from __future__ import annotations

import sympy as sp

from derive.model import Guard, ImpactModel, Symmetry


def _chain(n: int) -> tuple[list[sp.Symbol], sp.Expr, dict[sp.Symbol, float], sp.Expr, sp.Expr]:
    """Coordinates, Lagrangian, parameter defaults and tip position of an n-link chain."""
    q = [sp.Symbol(f"q{i + 1}", real=True) for i in range(n)]
    qd = [sp.Symbol(f"q{i + 1}_dot", real=True) for i in range(n)]
    m = [sp.Symbol(f"m{i + 1}", real=True) for i in range(n)]
    length = [sp.Symbol(f"l{i + 1}", real=True) for i in range(n)]
    g = sp.Symbol("g", real=True)
    x = y = vx = vy = sp.Integer(0)
    lagrangian = sp.Integer(0)
    for i in range(n):
        x += length[i] * sp.sin(q[i])
        y -= length[i] * sp.cos(q[i])
        vx += length[i] * sp.cos(q[i]) * qd[i]
        vy += length[i] * sp.sin(q[i]) * qd[i]
        lagrangian += m[i] / 2 * (vx**2 + vy**2) - m[i] * g * y
    params: dict[sp.Symbol, float] = {}
    for i in range(n):
        params[m[i]] = 1.0 + 0.25 * i
        params[length[i]] = 1.0 - 0.1 * i
    params[g] = 9.81
    return q, lagrangian, params, x, y


def n_link_pendulum(n: int) -> ImpactModel:
    """A planar chain of n point masses on massless rods, hanging from a pivot.

    Coordinates ``q1..qn`` are absolute link angles from the downward vertical;
    link i has length ``l_i`` and carries mass ``m_i`` at its end.  The guard
    ``floor`` is reached when the tip drops to depth ``d`` below the pivot:
    h = sum_i l_i cos(q_i) - d.

    Args:
        n: number of links (>= 1).

    Returns:
        The model; its Lagrangian is
        L = sum_i m_i/2 |v_i|^2 - g sum_i m_i y_i with y_i = -sum_{j<=i} l_j cos q_j.
    """
    if n < 1:
        raise ValueError("n_link_pendulum needs n >= 1")
    q, lagrangian, params, _, tip_y = _chain(n)
    d = sp.Symbol("d", real=True)
    params[d] = 0.8 * sum(1.0 - 0.1 * i for i in range(n))
    floor = Guard(name="floor", h=-tip_y - d)
    return ImpactModel(
        name=f"pendulum_{n}",
        coordinates=q,
        lagrangian=lagrangian,
        parameters=params,
        guards=[floor],
        description=f"{n}-link planar pendulum whose tip strikes a floor",
    )


def double_pendulum_wall() -> ImpactModel:
    """A double pendulum whose tip strikes a vertical wall at x = w (a moving-guard control).

    Not in the papers: a dense, configuration-dependent M(q) exercises the
    general (non-diagonal) reset path.  h = l1 sin q1 + l2 sin q2 - w.
    """
    q, lagrangian, params, tip_x, _ = _chain(2)
    w = sp.Symbol("w", real=True)
    return ImpactModel(
        name="double_pendulum_wall",
        coordinates=q,
        controls=[w],
        lagrangian=lagrangian,
        parameters=params,
        guards=[Guard(name="wall", h=tip_x - w)],
        description="double pendulum striking a wall at x = w",
    )


def dumbbell() -> ImpactModel:
    """A planar dumbbell whose end strikes a floor at height v and sticks (no slip) at impact.

    Not in the papers.  Coordinates: centre (x, y) and angle phi; two point
    masses m/2 at distance l/2 from the centre, so the inertia is m l^2/4.  The
    end at (x + l/2 cos phi, y + l/2 sin phi) strikes the floor y = v:
    h = v - y - l/2 sin(phi).  The no-slip form d(x + l/2 cos phi) =
    dx - l/2 sin(phi) dphi is *not* M-orthogonal to dh, so its lift
    eta_g = eta o pi_g differs from eta (unlike the paper's disk).
    """
    x, y, phi, v = sp.symbols("x y phi v", real=True)
    xd, yd, phid = sp.symbols("x_dot y_dot phi_dot", real=True)
    m, length, g = sp.symbols("m l g", real=True)
    inertia = m * length**2 / 4
    lagrangian = m / 2 * (xd**2 + yd**2) + inertia / 2 * phid**2 - m * g * y
    h = v - y - length / 2 * sp.sin(phi)
    return ImpactModel(
        name="dumbbell",
        coordinates=[x, y, phi],
        controls=[v],
        lagrangian=lagrangian,
        parameters={m: 1.5, length: 0.6, g: 9.81},
        guards=[Guard(name="floor", h=h, constraints=({x: 1, phi: -length / 2 * sp.sin(phi)},))],
        description="dumbbell whose end strikes a floor and does not slip",
    )


def free_disk(with_gravity: bool = True) -> ImpactModel:
    """The planar disk of paper 1, Example 1, on a fixed horizontal table.

    Built through the Python API (the TOML twin is ``bouncing_disk`` with the
    controls fixed), it checks that both model forms agree.
    """
    x, y, th = sp.symbols("x y theta", real=True)
    xd, yd, thd = sp.symbols("x_dot y_dot theta_dot", real=True)
    m, r, inertia, g = sp.symbols("m R I g", real=True)
    lagrangian = m / 2 * (xd**2 + yd**2) + inertia / 2 * thd**2 - (m * g * y if with_gravity else 0)
    return ImpactModel(
        name="free_disk",
        coordinates=[x, y, th],
        lagrangian=lagrangian,
        parameters={m: 1.0, r: 0.1, inertia: 0.005, g: 9.81},
        guards=[Guard("table", -y + r, constraints=({x: 1, th: r},))],
        symmetries=[Symmetry("rotation", {th: 1})],
    )


def chain_wall_toml(n: int, definitions: bool = False) -> str:
    """The model file a user writes for a planar chain of n equal links against a wall.

    n links of length ``l`` with a point mass ``m`` at each joint and at the tip hang from a
    pivot; ``q_i`` is link i's absolute angle from the downward vertical, so joint k moves with
    velocity l sum_{i<=k} (cos q_i, sin q_i) q_i_dot and
    L = m/2 sum_k |v_k|^2 + m g l sum_j (n - j + 1) cos q_j.  The tip,
    x_tip = l (sin q_1 + ... + sin q_n), strikes a vertical wall at x = d = 0.12 n (elastic; the
    chain reaches 0.25 n).  At n = 5 this is ``tests/models/chain5_wall.toml``; the file grows as
    n^2 (about 2,500 characters at n = 10).  With ``definitions``, the joints' positions and
    velocities are a ``[definitions]`` table (x_k = x_{k-1} + l sin q_k, vx_k = vx_{k-1} +
    l cos q_k q_k_dot, ...), L = m/2 sum_k (vx_k^2 + vy_k^2) - m g sum_k y_k and h = x_n - d: the
    same model, in a file that grows as n (needed from n = 15 on, where the Lagrangian written
    out exceeds the 4,000-character cap of one expression string).
    """
    if n < 1:
        raise ValueError("chain_wall_toml needs n >= 1")
    terms = []
    for k in range(1, n + 1):
        c = " + ".join(f"cos(q{i})*q{i}_dot" for i in range(1, k + 1))
        s = " + ".join(f"sin(q{i})*q{i}_dot" for i in range(1, k + 1))
        terms += [f"({c})**2", f"({s})**2"]
    potential = " + ".join(f"{n - j + 1}*cos(q{j})" for j in range(1, n + 1))
    tip = " + ".join(f"sin(q{i})" for i in range(1, n + 1))
    coords = ", ".join(f'"q{i}"' for i in range(1, n + 1))
    lagrangian = f"m*l**2/2*({' + '.join(terms)}) + m*g*l*({potential})"
    h = f"l*({tip}) - d"
    table: list[str] = []
    if definitions:
        kinetic = " + ".join(f"vx{k}**2 + vy{k}**2" for k in range(1, n + 1))
        lagrangian = f"m/2*({kinetic}) - m*g*({' + '.join(f'y{k}' for k in range(1, n + 1))})"
        h = f"x{n} - d"
        table = ["[definitions]"]
        for k in range(1, n + 1):
            prev = (f"x{k - 1} + ", f"y{k - 1} ", f"vx{k - 1} + ", f"vy{k - 1} + ") if k > 1 else ("", "", "", "")
            table += [
                f'x{k} = "{prev[0]}l*sin(q{k})"',
                f'y{k} = "{prev[1]}-l*cos(q{k})"' if k == 1 else f'y{k} = "{prev[1]}- l*cos(q{k})"',
                f'vx{k} = "{prev[2]}l*cos(q{k})*q{k}_dot"',
                f'vy{k} = "{prev[3]}l*sin(q{k})*q{k}_dot"',
            ]
        table.append("")
    return "\n".join(
        [
            f'name = "chain{n}_wall"',
            f'description = "{n}-link planar pendulum chain whose tip strikes a vertical wall at x = d (elastic)"',
            f"coordinates = [{coords}]",
            f'lagrangian = "{lagrangian}"',
            "",
            "[parameters]",
            "m = 1.0",
            "l = 0.25",
            "g = 9.81",
            f"d = {0.12 * n:.2f}",
            "",
            *table,
            "[[guards]]",
            'name = "wall"',
            f'h = "{h}"',
            "",
        ]
    )
