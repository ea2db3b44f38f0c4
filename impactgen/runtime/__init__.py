"""The runtime layer: render, compile, cache and call the generated code.

Built on :mod:`derive` only (its function specs and numerical evaluators); usable from Python
without the command line.

* :mod:`impactgen.runtime.codegen` — function specs printed as C99 and CasADi through the
  Jinja templates (``templates/``);
* :mod:`impactgen.runtime.cbuild` — compiling a generated directory into a shared library and
  loading it with ctypes (content-hash cache);
* :mod:`impactgen.runtime.compiled` — the compiled section maps, reset laws and flights as
  Python callables;
* :mod:`impactgen.runtime.lockstep` — batches of compiled calls in lockstep;
* :mod:`impactgen.runtime.output` — output directories and atomic file writes.
"""
