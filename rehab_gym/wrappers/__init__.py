"""Wrappers around the environments that change what a policy sees or what its action
means, not the session.

They live outside ``rehab_gym/envs/`` on purpose: the simulator's fingerprint
(:mod:`rehab_gym.sources`) covers ``envs/``, so a wrapper there would invalidate every
cached ground truth although no session changes.
"""

from __future__ import annotations

from rehab_gym.wrappers.residual_action import ResidualAction
from rehab_gym.wrappers.visit_summary import VisitSummaryObservation

__all__ = ["ResidualAction", "VisitSummaryObservation"]
