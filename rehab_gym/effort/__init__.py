"""Effort models: nested (tensor-product) polynomials, their fit, critical points, storage.

The paper's pipeline: fit ``N_EMG ~ p(x, z, y)`` by least squares
(:meth:`NestedPolynomial.fit` or the streaming :class:`RecursiveNestedFit`), find every
critical point in the workspace (:meth:`NestedPolynomial.critical_points`), classify each by
Sylvester's criterion, and take the least-effort minimum (:meth:`NestedPolynomial.minimum`).
"""

from __future__ import annotations

from rehab_gym.effort.critical_points import (
    KINDS,
    BoxMinimum,
    CriticalPoint,
    CriticalPointSearch,
    classify_hessian,
    find_minimum,
    hessian_uncertainty,
    leading_principal_minors,
    search_critical_points,
)
from rehab_gym.effort.fitting import (
    FitReport,
    cross_validated_r2,
    fit_nested_polynomial,
)
from rehab_gym.effort.nested_polynomial import NestedPolynomial
from rehab_gym.effort.rls import RecursiveNestedFit
from rehab_gym.effort.serialization import FORMAT_NAME, FORMAT_VERSION

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "KINDS",
    "BoxMinimum",
    "CriticalPoint",
    "CriticalPointSearch",
    "FitReport",
    "NestedPolynomial",
    "RecursiveNestedFit",
    "classify_hessian",
    "cross_validated_r2",
    "find_minimum",
    "fit_nested_polynomial",
    "hessian_uncertainty",
    "leading_principal_minors",
    "search_critical_points",
]
