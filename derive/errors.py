"""Exception classes for model loading, validation and derivation.

Every user mistake surfaces as a :class:`ModelError` (or a subclass) whose
message names the model, the part that is wrong (file, key, guard, coordinate)
and, where it is evident, what would fix it.  The CLI prints ``str(error)`` and
exits with status 2; it never shows a traceback for these.
"""

from __future__ import annotations


class ModelError(Exception):
    """Base class: a model (file or Python API) that impactgen cannot accept.

    Args:
        message: what is wrong and, where evident, how to fix it.
        model: the model's name, if known.
        part: the offending part, e.g. ``"guard 'table'"`` or ``"key 'lagrangian'"``.
        source: the model file, if the model came from one.
    """

    def __init__(
        self,
        message: str,
        *,
        model: str | None = None,
        part: str | None = None,
        source: str | None = None,
    ) -> None:
        self.message = message
        self.model = model
        self.part = part
        self.source = source
        super().__init__(self._render())

    def _render(self) -> str:
        where = []
        if self.source:
            where.append(self.source)
        if self.model:
            where.append(f"model '{self.model}'")
        if self.part:
            where.append(self.part)
        prefix = ": ".join(where)
        return f"{prefix}: {self.message}" if prefix else self.message

    def with_context(self, *, model: str | None = None, source: str | None = None) -> ModelError:
        """Return a copy of this error with the model name and source filled in."""
        err = type(self)(
            self.message,
            model=self.model or model,
            part=self.part,
            source=self.source or source,
        )
        return err


class ModelFileError(ModelError):
    """The model file cannot be read or is not valid TOML, or the model is unknown."""


class SchemaError(ModelError):
    """A required key is missing, a key is unknown, or a value has the wrong type."""


class NameConflictError(ModelError):
    """A name is declared twice, is reserved, or is not a valid identifier."""


class ExpressionError(ModelError):
    """An expression string is rejected by the whitelist parser (see derive.expr)."""


class UnsafeExpressionError(ExpressionError):
    """An expression uses a forbidden construct: attribute access, subscripts,
    lambdas, strings, comprehensions or calls to undeclared functions."""


class ExpressionLimitError(ExpressionError):
    """An expression exceeds the length, nesting-depth or exponent limits."""


class UnknownNameError(ExpressionError):
    """An expression uses a name that is not declared where it is used."""


class LagrangianError(ModelError):
    """The Lagrangian is not of the natural form L = 1/2 q_dot^T M(q) q_dot - V(q)."""


class LinearVelocityTermError(LagrangianError):
    """L contains terms linear in the velocities (gyroscopic / magnetic terms)."""


class VelocityDependentPotentialError(LagrangianError):
    """A term of L depends on the velocities non-polynomially (e.g. cos(x_dot))."""


class NonQuadraticKineticError(LagrangianError):
    """The velocity-dependent part of L is a polynomial of degree > 2."""


class MassMatrixError(ModelError):
    """The mass matrix is not symmetric positive definite at the default parameters."""


class ForceError(ModelError):
    """A generalised force or the Rayleigh dissipation function is malformed: an unknown
    coordinate, a dissipation function that is not a quadratic form in the velocities, or one
    that is not positive semi-definite."""


class GuardError(ModelError):
    """A guard does not depend on the coordinates, or zero is not a regular value."""


class PositionMapError(ModelError):
    """A guard's position map (relabelling at impact) or its impact model is malformed: an unknown
    coordinate, a velocity in a map of positions, or a map that takes a point of the guard beyond
    a guard (outside the admissible side of the next phase)."""


class ConstraintError(ModelError):
    """Guard constraint forms name unknown coordinates or are linearly dependent
    (among themselves, or on dh on the guard)."""


class SymmetryError(ModelError):
    """A symmetry generator is malformed (unknown coordinate, velocity-dependent
    or identically zero).  Non-invariance is only a warning."""


class MassConditioningError(MassMatrixError):
    """The mass matrix is positive definite but so badly conditioned at the default
    parameters that double-precision arithmetic cannot use it."""


class NumericRangeError(ModelError):
    """A number (literal, parameter default, domain bound) or a constant subexpression
    is outside the range impactgen evaluates reliably, or is not a finite real."""


class BudgetExceededError(ModelError):
    """A validation or derivation step exceeded its wall-clock budget (see derive.budget)."""


class DerivationError(ModelError):
    """An unexpected failure inside the derivation (a SymPy, NumPy or arithmetic error),
    reported at the boundary of :mod:`derive` with the model part it concerns.

    Attributes:
        original: the original exception's type name (``"TypeError"`` ...).
    """

    def __init__(
        self,
        message: str,
        *,
        model: str | None = None,
        part: str | None = None,
        source: str | None = None,
        original: str | None = None,
    ) -> None:
        self.original = original
        super().__init__(message, model=model, part=part, source=source)

    def with_context(self, *, model: str | None = None, source: str | None = None) -> ModelError:
        """Return a copy of this error with the model name and source filled in."""
        return DerivationError(
            self.message,
            model=self.model or model,
            part=self.part,
            source=self.source or source,
            original=self.original,
        )


class UnsupportedModelError(ModelError):
    """A valid model uses something impactgen does not support yet; the message says what, in one line."""
