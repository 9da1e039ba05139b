"""The probe policy's choice as a residual agent's reference (``residual_center: probe``).

A residual agent about the population centre (``residual_center: population``) starts
where :class:`~rehab_gym.agents.policies.PopulationCircle` sits and must learn from
reward alone how far this patient's circle lies from it. The probe policy
(:class:`~rehab_gym.agents.probe.ProbeAndVerify`) already moves toward each patient's
circle, learnt by regression from the train patients' maps. Here it plays each
session's opening (its probe at the population centre, then the dwell on its
predicted centre), and once it holds its final centre the agent's action is an offset
from that centre:

    ``env_action = lead`` until the probe policy holds its final centre, then
    ``env_action = clip(lead + scale * clip(a, -1, 1), -1, 1)``,

with ``lead`` the probe policy's action (from then on its final centre's, constant).
The untrained agent (actions near 0) so plays the probe policy, and learns only what
its regression misses. Each observation gets 4 entries appended: whether the probe
policy holds its final centre (0 or 1), and its action (3 entries, normalised action
units): the reference the agent's offset is taken from.

:class:`ProbeLeadIn` is the map for a batch of sessions; :class:`VecProbeLeadIn` the
stable-baselines3 wrapper (training); a trained agent's ``predict`` builds its own
(:mod:`rehab_gym.agents.trained`). This is an addition beside the paper's method.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from rehab_gym.agents.probe import ProbeAndVerify
from rehab_gym.wrappers.residual_action import DEFAULT_SCALE, check_scale, offset_action

#: entries appended to each observation: the hold flag, then the probe policy's action
N_EXTRA = 4


def lead_in_space(space: spaces.Box, action_dim: int) -> spaces.Box:
    """``space`` with the flag in [0, 1] and the lead action in [-1, 1] appended."""
    low = np.r_[space.low, 0.0, -np.ones(action_dim)].astype(np.float32)
    high = np.r_[space.high, 1.0, np.ones(action_dim)].astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


class ProbeLeadIn:
    """The probe policy's opening and the offsets after it, for a batch of sessions.

    Args:
        env_or_map: the environment (bare, wrapped or vectorised) or its action map.
        scale: how far an action of 1 moves from the probe's centre (normalised action
            units, as :class:`~rehab_gym.wrappers.residual_action.ResidualMap`'s).
        model: the probe model (default the committed one).
    """

    def __init__(
        self, env_or_map: Any, scale: float = DEFAULT_SCALE, model: dict[str, Any] | None = None
    ) -> None:
        self.probe = ProbeAndVerify(env_or_map, model=model)
        self.scale = check_scale(scale)
        self._lead = np.zeros((0, 0), np.float32)
        self._held = np.zeros(0, bool)

    def observe(self, observation: Any, episode_start: Any = None) -> NDArray[np.float32]:
        """The observations with the 4 entries appended; the probe policy decides its
        next actions from them (episodes start at ``episode_start`` or, without it, at
        the session time 0)."""
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        rows = np.atleast_2d(obs)
        lead, _ = self.probe.predict(rows, episode_start=episode_start)
        self._lead = np.atleast_2d(np.asarray(lead, dtype=np.float32))
        self._held = np.array([ep.phase == "hold" for ep in self.probe.episode_states])
        out = np.c_[rows, self._held.astype(np.float32), self._lead].astype(np.float32)
        return out[0] if single else out

    def act(self, action: Any) -> NDArray[np.float32]:
        """The env's actions for the agent's (one, or a batch) after :meth:`observe`."""
        single = np.ndim(action) == 1
        a = np.atleast_2d(action)
        if a.shape != self._lead.shape:
            raise ValueError(
                f"actions of shape {self._lead.shape} expected after the last observation, "
                f"got {a.shape}"
            )
        offset = offset_action(self._lead, self.scale, a)
        out = np.where(self._held[:, None], offset, self._lead).astype(np.float32)
        return out[0] if single else out


class VecProbeLeadIn(VecEnvWrapper):  # type: ignore[misc]
    """SB3's view of :class:`ProbeLeadIn`: every environment's session opens with the
    probe policy, and its actions after that are offsets from the probe's centre.

    A finished episode's last observation (``info["terminal_observation"]``) gets the
    entries of the episode it ends; the next episode's first observation starts the
    probe afresh. Wrap it in ``VecNormalize`` and ``VecFrameStack`` as usual.

    Args:
        venv: a vector env of ``RehabCircle-v1`` environments.
        scale: as :class:`ProbeLeadIn`'s.
        model: the probe model (default the committed one).
    """

    def __init__(
        self, venv: VecEnv, scale: float = DEFAULT_SCALE, model: dict[str, Any] | None = None
    ) -> None:
        self.lead_in = ProbeLeadIn(venv, scale, model)
        dim = int(np.prod(venv.action_space.shape))
        super().__init__(venv, observation_space=lead_in_space(venv.observation_space, dim))

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        return self.lead_in.observe(obs, episode_start=np.ones(self.num_envs, bool))

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.lead_in.act(actions))

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        held, lead = self.lead_in._held.copy(), self.lead_in._lead.copy()
        for i in np.flatnonzero(dones):
            last = infos[i].get("terminal_observation")
            if last is not None:  # with the entries of the episode it ends
                extra = np.r_[float(held[i]), lead[i]]
                infos[i]["terminal_observation"] = np.r_[last, extra].astype(np.float32)
        return self.lead_in.observe(obs, episode_start=dones), rewards, dones, infos
