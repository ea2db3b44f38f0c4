"""Models that the committed verification report adds to the built-in ones (verify.report.EXTRA_MODELS).

Not built-in models: ``impactgen run``/``regen`` and ``derive.builtin_names`` do not see them.
``chain2_wall.toml`` is a numerically integrated model (a double pendulum against a wall, whose
flight is DOP853 in C), a copy of tests/models/chain2_wall.toml that
tests/verify/test_agreement_numerical.py keeps identical to it.
"""
