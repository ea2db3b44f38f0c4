"""The templates, shipped as the package data of ``impactgen.templates`` (pyproject.toml's package-dir).

``c/`` holds the Jinja templates of the generated C and, in ``c/runtime/``, the static C runtime
that the emitter pastes into every generated NAME.h and NAME.c, ``casadi/`` the template of the generated CasADi module;
:data:`impactgen.runtime.codegen.TEMPLATES` is this folder, in a source checkout and in an
installed wheel alike.
"""
