"""Paper 1 (Clark & Kassabova, *Orientation Control of the Bouncing Ball*): its claims, reproductions and references.

* :mod:`verify.paper1.paper1_claims`, :mod:`verify.paper1.paper1_extra_claims` — the paper's equations and statements
  checked against the derivation;
* :mod:`verify.paper1.controllability` — the controllability map (§V.A, Figs. 3 and 4, Table 1);
* :mod:`verify.paper1.polar_figures` — Figs. 3 and 4 drawn;
* :mod:`verify.paper1.disk_sim` — an independent simulator of the disk on the moving table;
* :mod:`verify.paper1.limit_cycle` — the limit cycle on the parabola (§VI).
"""
