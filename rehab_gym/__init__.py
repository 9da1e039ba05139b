"""rehab_gym: a simulator for adaptive robotic rehabilitation with the human in the loop."""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
