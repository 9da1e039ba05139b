"""A batch of therapy sessions stepped in one call, their compiled intervals on threads.

``gym.make_vec("RehabCircle-v1", num_envs=N, vectorization_mode="vector_entry_point")``
(and the same for v0) builds a :class:`RehabCircleVectorEnv`: ``N`` environments in one
process, each with its own patients' scenes (its own ``MjModel``/``MjData``) and its
own generator. A step checks every action, then runs the environments' steps on
``threads`` threads, the calling one among them: the step's environments form one queue,
and each thread takes the next one and runs its whole step (its Python: the path, the
interval's random draws, then the summary and the score; and between them its decision
interval, one compiled call, which holds no GIL once numba has read its arguments), then
takes the next, until none is left. A thread takes its turn at Python only while no
other thread is in it, waiting for it spinning in compiled code without the GIL, so
while one thread runs an environment's Python the others run their intervals, none
sleeps at the GIL, and a slower core simply takes fewer environments
(:class:`_Workers`, :mod:`rehab_gym.compiled.handover`). No subprocesses, no pickling,
no pipes. Between steps the workers spin for a few milliseconds, then sleep.

The same seeds give the same sessions as ``N`` single environments made with
``gym.make`` (bit for bit: the parts are ``step``'s own, and each environment draws only
from its own generator, whichever thread runs it). Seeding and autoreset follow
Gymnasium 1.x's vector conventions, as :class:`gymnasium.vector.SyncVectorEnv` does:
``reset(seed=s)`` seeds environment ``i`` with ``s + i``; ``autoreset_mode`` is
``NextStep`` (default: the step after an episode's end resets that environment and
returns its first observation with reward 0), ``SameStep`` (the reset happens in the
same step; the last observation and info are in ``info["final_obs"]`` and
``info["final_info"]``) or ``Disabled`` (``reset(options={"reset_mask": mask})``
resets the chosen ones). ``max_episode_steps`` truncates as
:class:`gymnasium.wrappers.TimeLimit` does; ``make_vec`` passes one it is given (the
registrations set none: a session ends itself).

stable-baselines3 drives it through :class:`rehab_gym.agents.vec_env.BatchedVecEnv`;
TorchRL's ``GymWrapper`` through :class:`NumericInfo`, which leaves a vector env's
``info`` numbers only.
"""

from __future__ import annotations

import itertools
import os
import sys
import threading
import weakref
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from rehab_gym.compiled import handover
from rehab_gym.envs.session_env import TherapySessionEnv, run_job

try:  # gymnasium >= 1.1
    from gymnasium.vector import AutoresetMode

    _MODES: dict[str, Any] = {m.value: m for m in AutoresetMode}
except ImportError:  # gymnasium 1.0: next-step autoreset, the only mode it has
    AutoresetMode = None  # type: ignore[assignment,misc]
    _MODES = {"NextStep": "NextStep"}


def available_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class RehabCircleVectorEnv(gym.vector.VectorEnv):  # type: ignore[misc]
    """``num_envs`` environments of class ``env_class`` stepped together (module docstring).

    Args:
        num_envs: how many sessions run side by side.
        env_class: the single environment (:class:`~rehab_gym.envs.rehab_circle_v0.RehabCircleEnv`
            or :class:`~rehab_gym.envs.rehab_circle_v1.RehabCircleV1Env`); every other
            keyword argument goes to it, the same for every environment.
        threads: threads that run the intervals, the calling thread one of them (default:
            the cores available, at most ``num_envs``); 1 runs them one after the other in
            the calling thread.
        autoreset_mode: ``"NextStep"``, ``"SameStep"`` or ``"Disabled"`` (or the
            :class:`gymnasium.vector.AutoresetMode`).
        max_episode_steps: truncate an episode after this many steps (``None``: only
            the session's own end).
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        env_class: type[TherapySessionEnv],
        threads: int | None = None,
        autoreset_mode: Any = "NextStep",
        max_episode_steps: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        mode = self._check_settings(num_envs, threads, autoreset_mode, max_episode_steps)
        envs = [env_class(**env_kwargs) for _ in range(num_envs)]
        self._adopt(envs, threads, mode, max_episode_steps)

    @classmethod
    def of_envs(
        cls,
        envs: list[TherapySessionEnv],
        *,
        threads: int | None = None,
        autoreset_mode: Any = "NextStep",
        max_episode_steps: int | None = None,
    ) -> RehabCircleVectorEnv:
        """A batch of environments built already, each with settings of its own (the
        training's evaluation: one environment per validation patient). They must be of
        one class, with the same spaces; ``threads``, ``autoreset_mode`` and
        ``max_episode_steps`` as for the constructor."""
        envs = list(envs)
        if not envs:
            raise ValueError("of_envs needs at least one environment")
        first = envs[0]
        for env in envs:
            if not isinstance(env, TherapySessionEnv):
                raise TypeError(
                    f"of_envs takes RehabCircle environments (a gym.make env's .unwrapped), "
                    f"got {type(env).__name__}"
                )
            if type(env) is not type(first) or (
                env.observation_space != first.observation_space
                or env.action_space != first.action_space
            ):
                raise ValueError(
                    "of_envs needs environments of one class with the same observation "
                    "and action spaces"
                )
        if len({id(env) for env in envs}) != len(envs):  # two threads on one MjData
            raise ValueError("of_envs needs distinct environments, got one more than once")
        mode = cls._check_settings(len(envs), threads, autoreset_mode, max_episode_steps)
        batch = cls.__new__(cls)
        batch._adopt(envs, threads, mode, max_episode_steps)
        return batch

    @staticmethod
    def _check_settings(
        num_envs: int, threads: int | None, autoreset_mode: Any, max_episode_steps: int | None
    ) -> Any:
        """Refuse a setting out of range; the autoreset mode, as gymnasium's enum."""
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if threads is not None and (
            isinstance(threads, bool) or not isinstance(threads, int) or threads < 1
        ):
            raise ValueError(f"threads must be a positive integer, got {threads!r}")
        mode = getattr(autoreset_mode, "value", autoreset_mode)
        if mode not in _MODES:
            raise ValueError(
                f"autoreset_mode must be one of {', '.join(_MODES)}, got {autoreset_mode!r}"
            )
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, int)
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps must be None or a positive integer, got {max_episode_steps!r}"
            )
        return _MODES[mode]

    def _adopt(
        self,
        envs: list[TherapySessionEnv],
        threads: int | None,
        autoreset_mode: Any,
        max_episode_steps: int | None,
    ) -> None:
        """Take ``envs`` as the batch's environments, with the settings
        :meth:`_check_settings` has checked, its autoreset mode among them
        (``threads=None``: the cores available, at most one per environment)."""
        num_envs = len(envs)
        self.envs = envs
        self.num_envs = num_envs
        self.threads = min(num_envs, available_cores()) if threads is None else threads
        self.autoreset_mode = autoreset_mode
        self.max_episode_steps = max_episode_steps
        first = self.envs[0]
        self.metadata = {**first.metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = first.render_mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._workers: _Workers | None = None
        self._observations = np.zeros((num_envs, *first.observation_space.shape), np.float32)
        self._elapsed = np.zeros(num_envs, np.int64)
        self._autoreset = np.zeros(num_envs, np.bool_)

    # -- the batch, environment by environment ---------------------------------------
    def reset_one(
        self, i: int, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset environment ``i`` alone: its first observation and info."""
        obs, info = self.envs[i].reset(seed=seed, options=options)
        self._elapsed[i] = 0
        self._autoreset[i] = False
        return obs, info

    def step_each(
        self, actions: NDArray[np.floating], which: list[int] | None = None
    ) -> list[tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]]:
        """Step the environments ``which`` (default: all), environment ``which[k]`` with
        ``actions[k]``: each one's ``step`` returns, in order, with the time limit
        applied. No autoreset. Every action is checked before any environment moves."""
        idx = list(range(self.num_envs)) if which is None else list(which)
        if len(set(idx)) != len(idx):  # one session's interval would be prepared twice
            raise ValueError(f"which must not name an environment twice, got {idx}")
        actions = np.asarray(actions)
        if actions.shape[0] != len(idx):
            raise ValueError(
                f"actions must have one row per environment ({len(idx)}), got shape {actions.shape}"
            )
        envs = [self.envs[i] for i in idx]
        for env, a in zip(envs, actions, strict=True):
            env._check_action(a)  # raises before anything has changed
        items = list(zip(envs, actions, strict=True))
        if min(self.threads, len(items)) <= 1:
            results = [_whole_step(env, a) for env, a in items]
        else:
            if self._workers is None:
                self._workers = _Workers(self.threads - 1)
                weakref.finalize(self, self._workers.stop)  # a batch nobody closed
            results = self._workers.run(items)
        out = []
        for i, (obs, reward, terminated, truncated, info) in zip(idx, results, strict=True):
            self._elapsed[i] += 1
            if self.max_episode_steps is not None and self._elapsed[i] >= self.max_episode_steps:
                truncated = True
            out.append((obs, reward, terminated, truncated, info))
        return out

    # -- gymnasium's vector API -------------------------------------------------------
    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int) and not isinstance(seed, bool):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"seed must be None, an int or {self.num_envs} seeds, got {len(seeds)}"
                )
        options = dict(options) if options else {}
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, np.bool_)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({self.num_envs},) "
                    f"with at least one True, got {mask!r}"
                )
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask):
            self._observations[i], info = self.reset_one(
                int(i), seed=seeds[i], options=options or None
            )
            infos = self._add_info(infos, info, int(i))
        return self._observations.copy(), infos

    def step(
        self, actions: NDArray[np.floating]
    ) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict
    ]:
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(
                f"actions must have shape {self.action_space.shape}, got {actions.shape}"
            )
        rewards = np.zeros(self.num_envs)
        terminations = np.zeros(self.num_envs, np.bool_)
        truncations = np.zeros(self.num_envs, np.bool_)
        infos: dict[str, Any] = {}
        if self.autoreset_mode == _MODES["NextStep"]:
            stepped = [i for i in range(self.num_envs) if not self._autoreset[i]]
            for i in np.flatnonzero(self._autoreset):
                self._observations[i], info = self.reset_one(int(i))
                infos = self._add_info(infos, info, int(i))
        else:
            if self._autoreset.any():
                raise RuntimeError(
                    "with autoreset_mode Disabled, reset the finished environments "
                    "(reset(options={'reset_mask': ...})) before stepping again"
                )
            stepped = list(range(self.num_envs))
        results = self.step_each(actions[stepped], stepped) if stepped else []
        for i, (obs, reward, terminated, truncated, info) in zip(stepped, results, strict=True):
            rewards[i], terminations[i], truncations[i] = reward, terminated, truncated
            self._observations[i] = obs
            done = terminated or truncated
            if done and self.autoreset_mode == _MODES.get("SameStep"):
                infos = self._add_info(infos, {"final_obs": obs, "final_info": info}, i)
                self._observations[i], info = self.reset_one(i)
            elif done:
                self._autoreset[i] = True
            infos = self._add_info(infos, info, i)
        return self._observations.copy(), rewards, terminations, truncations, infos

    def _add_info(
        self, vector_infos: dict[str, Any], env_info: dict[str, Any], env_num: int
    ) -> dict[str, Any]:
        """Environment ``env_num``'s ``env_info`` added to the batch's ``vector_infos``,
        as :meth:`gymnasium.vector.VectorEnv._add_info` adds it: the same keys, values,
        dtypes and ``_key`` masks (the tests compare the two). Gymnasium's allocates a
        fresh mask for every key of every environment, even where the batch has one
        already: 17 to 25 µs per environment and step here, against 10 to 18 µs for this,
        which allocates only what is new."""
        n = self.num_envs
        for key, value in env_info.items():
            if key == "final_obs":  # kept whole, one object per environment
                array = vector_infos.get(key)
                if array is None:
                    array = np.full(n, None, dtype=object)
                array[env_num] = value
            elif isinstance(value, dict):
                array = self._add_info(vector_infos.get(key, {}), value, env_num)
            else:
                array = vector_infos.get(key)
                if array is None:
                    kind = type(value)
                    if kind is float or kind is int or kind is bool or issubclass(kind, np.number):
                        array = np.zeros(n, dtype=kind)
                    elif isinstance(value, np.ndarray):
                        array = np.zeros((n, *value.shape), dtype=value.dtype)
                    else:
                        array = np.full(n, None, dtype=object)
                array[env_num] = value
            mask_key = "_" + key
            mask = vector_infos.get(mask_key)
            if mask is None:
                mask = np.zeros(n, np.bool_)
            mask[env_num] = True
            vector_infos[key] = array
            vector_infos[mask_key] = mask
        return vector_infos

    def render(self) -> tuple[Any, ...] | None:
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call ``name`` on every environment (or read it, if it is not callable)."""
        return tuple(self.call_one(i, name, *args, **kwargs) for i in range(self.num_envs))

    def call_one(self, i: int, name: str, *args: Any, **kwargs: Any) -> Any:
        """Call ``name`` on environment ``i`` (or read it, if it is not callable). A
        ``reset`` called so starts the count of its episode's steps again, as
        ``TimeLimit``'s ``reset`` does in ``SyncVectorEnv``'s ``gym.make`` environments
        (a pending autoreset stays pending, as it does there)."""
        attr = getattr(self.envs[i], name)
        if not callable(attr):
            return attr
        out = attr(*args, **kwargs)
        if name == "reset":
            self._elapsed[i] = 0
        return out

    @property
    def np_random_seed(self) -> tuple[int, ...]:
        """Every environment's ``np_random_seed`` (as ``SyncVectorEnv`` gives it)."""
        return self.get_attr("np_random_seed")

    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        """Every environment's ``np_random`` (as ``SyncVectorEnv`` gives it)."""
        return self.get_attr("np_random")

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """The attribute ``name`` of every environment."""
        return tuple(getattr(env, name) for env in self.envs)

    def set_attr(self, name: str, values: Any) -> None:
        """Set ``name`` on every environment: one value for all, or one per environment."""
        if not isinstance(values, list | tuple):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"set_attr needs {self.num_envs} values, got {len(values)}")
        for env, value in zip(self.envs, values, strict=True):
            setattr(env, name, value)

    def close_extras(self, **kwargs: Any) -> None:
        # also runs from __del__ of a batch whose __init__ refused its arguments
        workers = getattr(self, "_workers", None)
        if workers is not None:
            workers.stop()
            self._workers = None
        for env in getattr(self, "envs", []):
            env.close()

    def __getstate__(self) -> dict[str, Any]:
        """Copies and pickles continue as the original would; the workers are started
        again when needed."""
        state = self.__dict__.copy()
        state["_workers"] = None
        return state


#: how many turns (about 0.5 µs each here) a waiting thread spins before it sleeps (or,
#: waiting for its turn at Python, before it waits at the GIL): a few milliseconds, longer
#: than a policy's forward pass between two steps, shorter than anything a user would
#: notice on a core that is otherwise idle
SPIN_TURNS = 10_000


def _whole_step(
    env: TherapySessionEnv,
    action: NDArray[np.floating],
    turn: NDArray[np.int64] | None = None,
    slot: int = 0,
) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
    """``env.step(action)`` in its parts (the action checked already): with ``turn``,
    the compiled interval runs as thread ``slot`` of a batch's threads, which takes its
    turn at Python again before it returns (:func:`rehab_gym.compiled.handover.run_in_turn`)."""
    path = env._begin_step(action)
    job, result = env._start_interval(path)
    if job is not None:
        ran = run_job(job) if turn is None else _run_in_turn(job, turn, slot)
        result = env._end_interval(job, ran)
    return env._finish_step(*result)


def _run_in_turn(job: Any, turn: NDArray[np.int64], slot: int) -> Any:
    """:func:`~rehab_gym.envs.session_env.run_job` of ``job`` by thread ``slot``, out of
    its turn at Python while it runs."""
    try:
        return handover.run_in_turn(turn, slot, SPIN_TURNS, *job.args)
    except Exception as exc:  # as run_job returns it
        turn[slot] = 1  # back in Python (a call numba refused never left it)
        return exc


class _Workers:
    """``n`` worker threads that, with the thread that steps, run a step's environments.

    The step's environments form one queue. Each thread takes the next one, runs its
    whole step (:func:`_whole_step`: its Python, its compiled interval, its Python
    again) and takes the next, until none is left, so a thread whose core is slower
    takes fewer. A thread takes its turn at Python only while no other is in it
    (:mod:`rehab_gym.compiled.handover`): while one runs an environment's Python, the
    others run their compiled intervals, and none sleeps at the GIL.

    Between steps a worker spins without the GIL for :data:`SPIN_TURNS` turns, then
    sleeps on a condition; the thread that steps waits for the workers the same way.
    ``go[k]`` and ``done[k]`` hold the number of the step worker ``k`` was last given and
    last finished (``-1`` in ``go``: stop). The threads hold no reference to the batch:
    its ``close`` stops them, and so does its collection when nobody closed it."""

    def __init__(self, n: int) -> None:
        self.turn = np.zeros(n + 1, np.int64)  # slot 0: the thread that steps
        self.go = np.zeros(n, np.int64)
        self.done = np.zeros(n, np.int64)
        self.step = 0
        self.items: list[tuple[TherapySessionEnv, NDArray[np.floating]]] = []
        self.results: list[Any] = []
        self.tickets = itertools.count()
        self.error: BaseException | None = None
        self.cond = threading.Condition()
        self.asleep = [False] * n
        self.caller_asleep = False
        self.threads = [
            threading.Thread(target=_serve, args=(self, k), name=f"rehab_gym_{k + 1}", daemon=True)
            for k in range(n)
        ]
        for thread in self.threads:
            thread.start()

    def run(self, items: list[tuple[TherapySessionEnv, NDArray[np.floating]]]) -> list[Any]:
        """The step of each environment of ``items`` with its action, in order (each
        one's five returns). No environment is left mid-step when this returns or
        raises; the first error of any thread is raised here once every thread is done,
        and no environment is begun after it."""
        self.step += 1
        step = self.step
        self.items, self.results = items, [None] * len(items)
        self.tickets, self.error = itertools.count(), None
        self.turn[0] = 1  # this thread is in Python
        self.go[:] = step
        self._wake_sleepers()
        try:
            self.take(0)
        except BaseException as exc:
            self.fail(exc)
        finally:
            self._wait(step)
        results, error = self.results, self.error
        self.items, self.results, self.error = [], [], None
        if error is not None:
            raise error
        return results

    def take(self, slot: int) -> None:
        """Thread ``slot``'s part of the step: the next environment of the queue, until
        none is left (or a thread failed). ``next`` of one shared ``itertools.count``
        hands each environment to one thread alone, even if two meet at the GIL."""
        items, results = self.items, self.results
        for i in self.tickets:
            if i >= len(items) or self.error is not None:
                return
            env, action = items[i]
            results[i] = _whole_step(env, action, self.turn, slot)

    def fail(self, exc: BaseException) -> None:
        """Note the step's first error (the rest stop taking environments)."""
        if self.error is None:
            self.error = exc

    def _wake_sleepers(self) -> None:
        if any(self.asleep):
            with self.cond:
                self.cond.notify_all()

    def _wait(self, step: int) -> None:
        """Until every worker has finished ``step``: spinning out of Python, then, after
        :data:`SPIN_TURNS` turns, asleep on the condition (a worker then wakes it)."""
        if handover.await_workers(self.turn, self.done, step, SPIN_TURNS):
            return
        with self.cond:
            self.caller_asleep = True
            self.turn[0] = 0  # asleep: out of Python
            try:
                for k, thread in enumerate(self.threads):
                    while self.done[k] != step:
                        if not thread.is_alive():  # it cannot be: _serve catches all
                            raise RuntimeError(f"the batch's worker {thread.name} stopped")
                        self.cond.wait(0.1)
            finally:
                self.turn[0] = 1
                self.caller_asleep = False

    def stop(self) -> None:
        """Stop the threads (after their current step). At the interpreter's exit it
        does not wait for them: daemon threads may then never end."""
        with self.cond:
            self.go[:] = -1
            self.turn[0] = 0  # the workers' turn at Python, to see the stop, is theirs
            self.cond.notify_all()
        if sys.is_finalizing():
            return
        for thread in self.threads:
            if thread is not threading.current_thread():
                thread.join()


def _serve(workers: _Workers, k: int) -> None:
    """Worker ``k``'s loop (slot ``k + 1`` of the turns): wait for a step and the turn at
    Python, take its part of the step (:meth:`_Workers.take`), note it done."""
    seen = finished = 0
    while True:
        if not handover.serve(workers.turn, workers.go, workers.done, k, finished, seen,
                              SPIN_TURNS):  # fmt: skip
            with workers.cond:
                workers.asleep[k] = True
                while workers.go[k] == seen:
                    workers.cond.wait()
                workers.asleep[k] = False
            handover.take_turn(workers.turn, k + 1, SPIN_TURNS)
        step = int(workers.go[k])
        if step < 0:
            workers.turn[k + 1] = 0
            return
        seen = step
        try:
            workers.take(k + 1)
        except BaseException as exc:  # raised on the stepping thread, after every thread
            workers.fail(exc)
        finished = step
        if workers.caller_asleep:  # (else it is set out of Python, by serve)
            with workers.cond:
                workers.done[k] = step
                workers.cond.notify_all()


class NumericInfo(gym.vector.VectorWrapper):  # type: ignore[misc]
    """A vector env whose ``info`` holds numbers only, for clients that turn every entry
    into an array (TorchRL's ``GymWrapper``, which cannot take text, dictionaries or
    lists there). Works on any gymnasium vector env; the observations, rewards and ends
    pass through unchanged. Of ``info`` (gymnasium's vector layout: each ``key`` with
    its ``_key`` mask):

    * arrays of booleans or numbers stay as they are, with their masks;
    * arrays of equal-length lists of numbers (``center_m``, ``tracking_rmse_xyz_mm``)
      become arrays of shape ``(num_envs, length)``, NaN in the rows the mask leaves out;
    * dictionaries (``reward_terms``, with faults ``faults``) are flattened to
      ``{key}_{entry}`` keys (``reward_terms_n_emg_mvc``), each with its own mask;
    * anything else (text: ``patient``, ``termination_reason``) is left out;
    * ``final_obs`` stays as it is and ``final_info`` (``autoreset_mode`` ``SameStep``)
      is made numeric the same way, kept whole under its own key.

    With TorchRL: ``GymWrapper(NumericInfo(gym.make_vec("RehabCircle-v1", num_envs=8,
    vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.DISABLED)))``
    and ``auto_register_info_dict()`` on it (README, *Clients*).
    """

    @property
    def autoreset_mode(self) -> Any:
        """The wrapped env's (TorchRL reads it to choose how it resets)."""
        return self.env.autoreset_mode

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, numeric_info(info, self.num_envs)

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, rewards, terminations, truncations, info = self.env.step(actions)
        return obs, rewards, terminations, truncations, numeric_info(info, self.num_envs)


def numeric_info(info: dict[str, Any], num_envs: int) -> dict[str, Any]:
    """``info`` of a vector env of ``num_envs`` with numbers only (:class:`NumericInfo`)."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if key.startswith("_"):
            continue
        mask = info.get(f"_{key}", np.ones(num_envs, np.bool_))
        if key == "final_obs":
            out[key], out[f"_{key}"] = value, mask
        elif isinstance(value, dict):
            inner = numeric_info(value, num_envs)
            if key == "final_info":
                out[key], out[f"_{key}"] = inner, mask
                continue
            for name, entry in inner.items():
                if not name.startswith("_"):
                    out[f"{key}_{name}"], out[f"_{key}_{name}"] = entry, inner[f"_{name}"]
        elif isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
            out[key], out[f"_{key}"] = value, mask
        elif isinstance(value, np.ndarray) and value.dtype == object:
            rows = _number_rows(value[mask])
            if rows is not None:
                full = np.full((num_envs, *rows.shape[1:]), np.nan)
                full[mask] = rows
                out[key], out[f"_{key}"] = full, mask
    return out


def _number_rows(values: NDArray[Any]) -> NDArray[np.float64] | None:
    """``values`` (lists of numbers, one per environment) stacked as floats, or ``None``
    if they are not all numbers of one length (text, say)."""
    if any(isinstance(v, str | bytes) for v in values):
        return None
    try:
        rows = np.array(values.tolist(), dtype=np.float64)
    except (TypeError, ValueError):
        return None
    return rows if rows.ndim >= 1 and rows.shape[0] == len(values) else None


def make_v0(num_envs: int = 1, **kwargs: Any) -> RehabCircleVectorEnv:
    """``RehabCircle-v0``'s vector entry point."""
    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

    return RehabCircleVectorEnv(num_envs, env_class=RehabCircleEnv, **kwargs)


def make_v1(num_envs: int = 1, **kwargs: Any) -> RehabCircleVectorEnv:
    """``RehabCircle-v1``'s vector entry point."""
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    return RehabCircleVectorEnv(num_envs, env_class=RehabCircleV1Env, **kwargs)
