"""Tests of impactgen.runtime: rendering, compiling, caching and calling the generated C and CasADi code."""
