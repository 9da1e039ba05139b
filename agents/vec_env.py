"""stable-baselines3's ``VecEnv`` over the batched environment (:mod:`rehab_gym.envs.vector`).

:class:`BatchedVecEnv` steps ``n`` sessions in one process, their compiled intervals on
threads, where ``SubprocVecEnv`` would start a process per environment and pickle every
step through a pipe. It follows SB3's conventions as ``DummyVecEnv`` does: an episode
that ends is reset in the same step, its last observation in
``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]`` set for a
truncation; ``seed()`` and ``set_options()`` apply at the next ``reset()``. With the
same seeds it gives the same transitions as ``DummyVecEnv`` over the single
environments (tested), so it is a drop-in replacement. With ``monitor=True`` (default)
it records each episode in ``info["episode"]`` exactly as SB3's ``Monitor`` wrapper of
every environment would (``r`` the return rounded to 6 digits, ``l`` its length, ``t``
the time since the start), and says so to ``env_is_wrapped(Monitor)``, so SB3's
logger and ``evaluate_policy`` treat it as ``DummyVecEnv`` of ``Monitor``-wrapped
environments; wrap it in ``VecNormalize`` as usual.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
    VecEnvWrapper,
)

from rehab_gym.envs.vector import RehabCircleVectorEnv
from rehab_gym.wrappers.residual_action import ResidualMap
from rehab_gym.wrappers.visit_summary import CELLS, MIN_VISITS, VisitMemory, summary_space


class BatchedVecEnv(VecEnv):  # type: ignore[misc]
    """SB3's ``VecEnv`` interface to a :class:`~rehab_gym.envs.vector.RehabCircleVectorEnv`.

    Args:
        batch: the batched environment (its own autoreset is not used: this class
            resets finished episodes the way SB3 expects).
        monitor: record episodes as SB3's ``Monitor`` does (module docstring).
    """

    def __init__(self, batch: RehabCircleVectorEnv, monitor: bool = True) -> None:
        if not isinstance(batch, RehabCircleVectorEnv):
            raise TypeError(
                f"BatchedVecEnv wraps a RehabCircleVectorEnv (gym.make_vec(..., "
                f"vectorization_mode='vector_entry_point').unwrapped), got {type(batch).__name__}"
            )
        self.batch = batch
        super().__init__(batch.num_envs, batch.single_observation_space, batch.single_action_space)
        # SB3's VecVideoRecorder reads the frame rate here: the sessions' own, a frame a
        # decision (SB3's base class sets only the render modes)
        self.metadata = {**self.metadata, "render_fps": batch.envs[0].metadata["render_fps"]}
        self._actions: np.ndarray | None = None
        self._obs = np.zeros((self.num_envs, *self.observation_space.shape), np.float32)
        self.monitor = monitor
        self._t_start = time.time()
        self._returns: list[list[float]] = [[] for _ in range(self.num_envs)]

    @classmethod
    def make(
        cls, env_class: Any, n_envs: int, *, monitor: bool = True, **kwargs: Any
    ) -> BatchedVecEnv:
        """``n_envs`` environments of ``env_class`` built with ``kwargs`` (``threads``
        and ``max_episode_steps`` go to the batch). Built from the class, as
        ``DummyVecEnv`` of ``env_class(...)`` would be, not from the registration: no
        ``max_episode_steps`` unless given, so an episode ends at its session's end
        (as with ``make_vec_env("RehabCircle-v1", ...)``: the registration sets none)."""
        return cls(RehabCircleVectorEnv(n_envs, env_class=env_class, **kwargs), monitor)

    @property
    def envs(self) -> list[Any]:
        """The environments, in order (as ``DummyVecEnv.envs``, without its wrappers)."""
        return self.batch.envs

    def reset(self) -> VecEnvObs:
        for i in range(self.num_envs):
            self._obs[i], self.reset_infos[i] = self.batch.reset_one(
                i, seed=self._seeds[i], options=self._options[i] or None
            )
            self._returns[i] = []
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async() must come before step_wait()")
        results = self.batch.step_each(self._actions)
        self._actions = None
        rewards = np.zeros(self.num_envs, np.float32)
        dones = np.zeros(self.num_envs, np.bool_)
        infos: list[dict[str, Any]] = []
        for i, (obs, reward, terminated, truncated, info) in enumerate(results):
            rewards[i] = reward
            dones[i] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            self._returns[i].append(float(reward))
            if dones[i]:
                if self.monitor:  # as SB3's Monitor writes it
                    info["episode"] = {
                        "r": round(sum(self._returns[i]), 6), "l": len(self._returns[i]),
                        "t": round(time.time() - self._t_start, 6),
                    }  # fmt: skip
                info["terminal_observation"] = obs
                obs, self.reset_infos[i] = self.batch.reset_one(i)
                self._returns[i] = []
            self._obs[i] = obs
            infos.append(info)
        return self._obs.copy(), rewards, dones, infos

    def close(self) -> None:
        self.batch.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [env.render() for env in self.batch.envs]

    def _chosen(self, indices: VecEnvIndices) -> list[Any]:
        return [self.batch.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._chosen(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env in self._chosen(indices):
            setattr(env, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """``method_name`` of the chosen environments. A ``reset`` called so starts its
        episode's step count and return again, as ``TimeLimit``'s and ``Monitor``'s
        ``reset`` do under ``DummyVecEnv``."""
        out = []
        for i in self._get_indices(indices):
            if not callable(getattr(self.batch.envs[i], method_name)):
                raise TypeError(
                    f"env_method: {method_name!r} is not a method of the environments "
                    "(get_attr reads attributes)"
                )
            out.append(self.batch.call_one(i, method_name, *method_args, **method_kwargs))
            if method_name == "reset":
                self._returns[i] = []
        return out

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """True for SB3's ``Monitor`` when ``monitor`` is on (this class does its work);
        the environments are wrapped in nothing else."""
        from stable_baselines3.common.monitor import Monitor

        wrapped = self.monitor and issubclass(Monitor, wrapper_class)
        return [wrapped for _ in self._get_indices(indices)]


class VecVisitSummary(VecEnvWrapper):  # type: ignore[misc]
    """SB3's view of :class:`rehab_gym.wrappers.visit_summary.VisitSummaryObservation`: every
    observation of every environment with its session's visit summary appended.

    A finished episode's last observation (``info["terminal_observation"]``) gets the
    summary of the episode it ends, and the next episode's first observation starts a
    fresh one. Wrap it in ``VecNormalize`` and ``VecFrameStack`` as usual (inside them:
    the summary is then normalised like the rest).

    Args:
        venv: a vector env of ``RehabCircle-v0`` or ``-v1`` environments.
        cells: the grid over the centre region (x, y, z).
        min_visits: decisions a cell needs before it can be the best one.
    """

    def __init__(
        self, venv: VecEnv, cells: Sequence[int] = CELLS, min_visits: int = MIN_VISITS
    ) -> None:
        fields = venv.get_attr("obs_fields", indices=[0])[0]
        self.memory = VisitMemory(fields, venv.num_envs, cells, min_visits)
        super().__init__(
            venv, observation_space=summary_space(venv.observation_space, self.memory.size)
        )

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        self.memory.reset()
        return self.memory.observe(obs)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        rows = np.array(obs, dtype=np.float32)
        for i in np.flatnonzero(dones):
            last = infos[i].get("terminal_observation")
            if last is None:
                self.memory.reset(int(i))
            else:  # the ending episode's last observation, with that episode's summary
                infos[i]["terminal_observation"] = self.memory.finish(int(i), last)
        return self.memory.observe(rows), rewards, dones, infos


class VecResidualAction(VecEnvWrapper):  # type: ignore[misc]
    """SB3's view of :class:`rehab_gym.wrappers.residual_action.ResidualAction`: every
    environment's action is ``residual`` applied to the policy's (an offset from the
    reference circle). Observations, rewards and episodes pass through unchanged.

    Args:
        venv: a vector env of ``RehabCircle-v0`` or ``-v1`` environments.
        residual: the map (:class:`~rehab_gym.wrappers.residual_action.ResidualMap`).
    """

    def __init__(self, venv: VecEnv, residual: ResidualMap) -> None:
        if residual.reference.shape != venv.action_space.shape:
            raise ValueError(
                f"the residual's reference has {residual.reference.size} entries; this "
                f"vector env's actions have shape {venv.action_space.shape}"
            )
        self.residual = residual
        super().__init__(venv)

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.residual(actions))

    def step_wait(self) -> VecEnvStepReturn:
        return self.venv.step_wait()
