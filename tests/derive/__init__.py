"""Tests of derive: the model files, the symbolic derivation, the Python maps and analyses."""
