"""The analysis layer: simulations and sweeps over the derived and compiled model.

Built on :mod:`derive` and :mod:`impactgen.runtime`; never imports :mod:`verify` or the CLI.

* :mod:`impactgen.analysis.simulate` — hybrid runs through flights, resets and contact phases;
* :mod:`impactgen.analysis.sweep` — chunked, resumable parameter sweeps on local or Dask executors;
* :mod:`impactgen.analysis.figures` — the deterministic figure style shared by every figure.
"""
