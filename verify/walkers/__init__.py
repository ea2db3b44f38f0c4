"""Claims on the walkers: the rimless wheel, the compass gait and the simplest walker.

* :mod:`verify.walkers.walker_claims` — their gaits and stability against the literature's closed forms.
"""
