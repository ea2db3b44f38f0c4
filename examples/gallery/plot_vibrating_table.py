"""
The ball on a vibrating table
=============================

The built-in ``vibrating_table``: a ball on a table moving as A sin(ωt), Newton's law with
restitution e at the moving table. Its Poincaré map, derived by :mod:`derive.stability`, has the
state (y_dot, t): the post-impact velocity and the impact phase. At the defaults (Γ = Aω²/g =
1.207, e = 0.5) its period-one orbit is exponentially stable, with two multipliers of modulus
e each (:doc:`/stability`). Runs of the map from three starts spiral into it; the hybrid run
from the fixed point bounces once per table period.
"""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

import derive
from derive.stability import find_periodic_orbit, poincare_step, simulate
from impactgen.analysis import simulate as hybrid

model = derive.load_builtin("vibrating_table")
p = {s.name: v for s, v in model.defaults.items()}
pm = poincare_step(model)  # the Python map on the section state (y_dot, t)
print("section state:", pm.names)

# %%
# The fixed point and its multipliers
# -----------------------------------
# Newton on P(x) - x from a run of the map, then the multipliers of DP at the fixed point.

runs = [simulate(pm.step, start, 40) for start in ([0.9, 0.015], [1.05, 0.012], [0.95, 0.022])]
orbit = find_periodic_orbit(pm.step, runs[0].states[-1], 1, roundoff=pm.roundoff)
((v_star, t_star),) = orbit.points
print(f"fixed point: y_dot = {v_star:.6f}, t = {t_star:.6f}")
print("multiplier moduli:", ", ".join(f"{abs(m):.6f}" for m in orbit.multipliers))
print("verdict:", orbit.verdict)

fig, ax = plt.subplots(figsize=(5, 4))
for steps in runs:
    states = np.asarray(steps.states)
    ax.plot(states[:, 1], states[:, 0], "o-", ms=3, lw=0.8)
ax.plot([t_star], [v_star], "k*", ms=12, label="period-one orbit")
ax.set_xlabel("impact phase t (s)")
ax.set_ylabel("post-impact velocity y_dot (m/s)")
ax.set_title("Poincaré iterates of the vibrating table")
ax.legend()

# %%
# A run from the fixed point
# --------------------------
# :func:`impactgen.analysis.simulate.simulate` flies and resets impact after impact; started on
# the table at the orbit's impact phase with the orbit's velocity, the ball returns to the table
# once per period T = 2π/ω.

y0 = p["A"] * np.sin(p["omega"] * t_star)
ball = hybrid.simulate(model, start=[y0, v_star], t0=t_star, impacts=5, backend="python")
print("ending:", ball.ending.kind, "-", ball.ending.message)
print("impact times:", ", ".join(f"{t:.6f}" for t in ball.impact_times()))

tt = np.linspace(ball.t[0], ball.t[-1], 400)
fig, ax = plt.subplots(figsize=(6, 3))
ax.plot(ball.t, ball.q[:, 0], label="ball y(t)")
ax.plot(tt, p["A"] * np.sin(p["omega"] * tt), label="table A sin(ωt)")
ax.set_xlabel("t (s)")
ax.set_ylabel("height (m)")
ax.legend(loc="upper right")
fig.tight_layout()
