"""Tests of verify: the papers' claims, the agreement report, the reproductions, the fuzzer and the acceptance corpus."""
