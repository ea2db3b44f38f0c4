"""Tests of The project as a whole: its layers, the installed wheel, the documentation and the examples."""
