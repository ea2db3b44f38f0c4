"""Tests of impactgen.analysis: simulation, sweeps and the progress display."""
