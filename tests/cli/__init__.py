"""Tests of impactgen.cli: the commands, their arguments and their messages."""
