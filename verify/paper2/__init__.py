"""Paper 2 (Sepulchre & Gerard, *Stabilization of periodic orbits in a wedge billiard*): claims and references.

* :mod:`verify.paper2.wedge_maps` — the wedge's flight and impact maps (eqs. (1)–(8)) from the derivation;
* :mod:`verify.paper2.wedge_sim` — an exact geometric simulator of the wedge (NumPy only);
* :mod:`verify.paper2.wedge_claims`, :mod:`verify.paper2.paper2_extra_claims_a`,
  :mod:`verify.paper2.paper2_extra_claims_b`, :mod:`verify.paper2.paper2_pending`,
  :mod:`verify.paper2.stability_claims` — the paper's statements checked;
* :mod:`verify.paper2.wedge_control`, :mod:`verify.paper2.pi_control`, :mod:`verify.paper2.energy_control`,
  :mod:`verify.paper2.general_wedge` — the PI law (13) and the low-gain law (15);
* :mod:`verify.paper2.paper_figures`, :mod:`verify.paper2.figures` — Figs. 3–5 and the PI region drawn.
"""
