"""Claims on the model zoo beyond the papers: the vibrating table and its sticking cycle.

* :mod:`verify.zoo.vibrating_table` — the ball on a sinusoidally vibrating table, closed forms;
* :mod:`verify.zoo.table_claims` — its period-one orbits, their stability and the sticking cycle.
"""
