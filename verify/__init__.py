"""impactgen's verification package.

Cross-backend checks and the papers' claims table arrive with the
verification issue; at this stage the checks live in ``tests/``.
"""
