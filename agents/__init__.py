"""Policies, training and evaluation, installed as ``rehab_gym.agents``.

This folder is mapped onto the ``rehab_gym.agents`` package (see ``pyproject.toml``),
so it never claims the top-level name ``agents`` that other distributions install.
Every policy implements stable-baselines3's ``predict(obs, state, episode_start,
deterministic)`` so one evaluator runs them all.
"""

from __future__ import annotations
