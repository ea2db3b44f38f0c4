"""impactgen's verification package: independent references and the papers' claims.

* :mod:`verify.paper2.wedge_sim` — an exact geometric simulator of the wedge billiard (NumPy only);
* :mod:`verify.casadi_bridge` — SymPy expressions rebuilt as CasADi graphs for AD checks;
* :mod:`verify.claims` — the claim record and the verdict vocabulary;
* :mod:`verify.paper2.wedge_claims` — paper 2's equations checked against the derivation.
"""
