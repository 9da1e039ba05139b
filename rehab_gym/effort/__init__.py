"""Effort models: nested (tensor-product) polynomials, their fit, critical points, storage.

The paper's pipeline: fit ``N_EMG ~ p(x, z, y)`` by least squares
(:func:`fit_nested_polynomial` or the streaming :class:`RecursiveNestedFit`), find every
critical point in the workspace (:func:`search_critical_points`, or
:func:`list_critical_points` for the points alone), classify each by Sylvester's criterion,
and take the least-effort minimum (:func:`find_minimum`). :func:`save_polynomial` and
:func:`load_polynomial` store a polynomial as JSON (:mod:`~rehab_gym.effort.serialization`).

:class:`NestedPolynomial` is the model alone (evaluation, exact derivatives): it imports only
the array kernels (``_tensor``) and the fit's statistics record (``fit_report``), and the
modules that work on polynomials import it. Imports point one way, with no cycle, not even
through imports inside functions (checked by ``tests/test_effort_imports.py``)::

    nested_polynomial <- fitting <- rls
                      <- classification <- critical_points <- minimum
                      <- _subdivision   <- critical_points, minimum
                      <- serialization
"""

from __future__ import annotations

from rehab_gym.effort.classification import (
    KINDS,
    classify_hessian,
    hessian_uncertainty,
    leading_principal_minors,
)
from rehab_gym.effort.critical_points import (
    CriticalPoint,
    CriticalPointSearch,
    list_critical_points,
    search_critical_points,
)
from rehab_gym.effort.fit_report import FitReport
from rehab_gym.effort.fitting import (
    cross_validated_r2,
    fit_nested_polynomial,
    interpolated_cv_r2,
)
from rehab_gym.effort.minimum import BoxMinimum, find_minimum
from rehab_gym.effort.nested_polynomial import NestedPolynomial
from rehab_gym.effort.rls import RecursiveNestedFit
from rehab_gym.effort.serialization import (
    FORMAT_NAME,
    FORMAT_VERSION,
    load_polynomial,
    polynomial_from_dict,
    polynomial_from_json,
    polynomial_to_dict,
    polynomial_to_json,
    save_polynomial,
)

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
    "interpolated_cv_r2",
    "leading_principal_minors",
    "list_critical_points",
    "load_polynomial",
    "polynomial_from_dict",
    "polynomial_from_json",
    "polynomial_to_dict",
    "polynomial_to_json",
    "save_polynomial",
    "search_critical_points",
]
