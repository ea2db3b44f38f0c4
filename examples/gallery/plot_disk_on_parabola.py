"""
The disk on the parabola (paper 1, Fig. 5)
==========================================

The built-in ``disk_on_parabola_vertical``: paper 1's disk, rolling without slip at each impact on
the parabola y = κx², in the vertical-offset approximation (the centre R above the parabola,
closed-form flights and a reduced Poincaré section; the true contact geometry is the built-in
``disk_on_parabola``, whose section is the full post-impact state: ``impactgen stability
disk_on_parabola``). Released from rest at (x, y, θ) = (0.3, 1.0, 0), it settles on a period-two
orbit, bouncing between x = ±0.570088 with no spin (:doc:`/stability`). The Poincaré map is
evaluated by the generated, compiled C where a C compiler is present
(:func:`impactgen.runtime.compiled.poincare_step`): 3000 bounces in one C call.
"""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

import derive
from derive.stability import orbit_from_trajectory, release, simulate
from impactgen.runtime import compiled

disk = derive.load_builtin("disk_on_parabola_vertical")
pm = compiled.poincare_step(disk)  # theta is cyclic: the state is (x, x_dot, y_dot, theta_dot)
print("map evaluated by:", pm.backend, "; section state:", pm.names)
run = simulate(pm, release(disk, pm, [0.3, 1.0, 0.0]), 3000)
states = np.asarray(run.states)

# %%
# The orbit and its multipliers
# -----------------------------
# The period is read off the settled tail of the run; Newton on P²(x) - x on the energy level
# of the run gives the orbit, and its multipliers are judged on that level.

orbit = orbit_from_trajectory(pm.step, run, [pm.energy])
print("period:", orbit.period)
print("impacts at x =", ", ".join(f"{x:+.6f}" for x in orbit.points[:, 0]))
print("multiplier moduli on the energy level:", ", ".join(f"{abs(m):.6f}" for m in orbit.level_multipliers))
print("verdict:", orbit.verdict)

# %%
# Settling on the cycle
# ---------------------
# The impact position alternates and converges slowly (the pair of multipliers of modulus
# 0.988658 on the energy level); the spin changes sign while it decays.

k = np.arange(len(states))
fig, (ax_x, ax_spin) = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
ax_x.plot(k, states[:, 0], ",", color="C0")
for x in orbit.points[:, 0]:
    ax_x.axhline(x, color="k", lw=0.6, ls="--")
ax_x.set_ylabel("impact position x")
ax_spin.plot(k, states[:, 3], ",", color="C1")
ax_spin.set_ylabel("spin theta_dot (rad/s)")
ax_spin.set_xlabel("bounce")
fig.tight_layout()
