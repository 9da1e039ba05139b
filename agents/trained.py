"""A trained stable-baselines3 agent behind the common ``predict`` protocol."""

from __future__ import annotations

import math
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym.agents.episodes import CENTER, N_EMG, TIME, EpisodeStates
from rehab_gym.wrappers.residual_action import DEFAULT_SCALE, ResidualMap
from rehab_gym.wrappers.visit_summary import MIN_VISITS, VisitMemory, check_cells

#: the decision length of a model saved before training recorded it (``env_decision_s``):
#: the envs' default, at which every such committed model was trained
UNRECORDED_DECISION_S = 0.1


def algorithm_class(algo: str) -> Any:
    """The stable-baselines3 (or sb3-contrib) class of ``algo`` (:data:`ALGORITHMS`)."""
    import sb3_contrib
    import stable_baselines3 as sb3

    from rehab_gym.agents.registry import ALGORITHMS

    classes = {
        "ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "a2c": sb3.A2C,
        "recurrentppo": sb3_contrib.RecurrentPPO, "tqc": sb3_contrib.TQC,
    }  # fmt: skip
    assert set(classes) == set(ALGORITHMS)
    if algo not in classes:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGORITHMS)}")
    return classes[algo]


def trained_name(algo: str, path: Path) -> str:
    """How a model is named in tables: ``PPO(best_model)``, or ``PPO(seed_2/best_model)``
    for a model under a training seed's folder (``rehab-gym train --seeds``), so that
    the seeds of one configuration stay apart."""
    seeds = [part for part in Path(path).parts if re.fullmatch(r"seed_\d+", part)]
    label = "/".join([*seeds[-1:], Path(path).stem])
    return f"{algo.upper()}({label})"


def policy_name(algo: str) -> str:
    """The policy ``algo`` trains: an LSTM for ``recurrentppo``, an MLP otherwise."""
    return "MlpLstmPolicy" if algo == "recurrentppo" else "MlpPolicy"


def _saved_policy_module(path: Path) -> str | None:
    """The module of the policy class a saved SB3 model holds (its zip's ``data``), or
    ``None`` where the file does not say."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = data["policy_class"]["__module__"]
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile):
        return None
    return module if isinstance(module, str) else None


def check_algorithm_of(algo: str, path: Path) -> None:
    """Refuse a model saved by another algorithm than ``algo`` (SB3 would fail inside
    its loading with an error about the policy's parts), naming the ones it may be."""
    from rehab_gym.agents.registry import ALGORITHMS

    saved = _saved_policy_module(path)
    if saved is None:
        return

    def module(a: str) -> str:
        return str(algorithm_class(a).policy_aliases[policy_name(a)].__module__)

    if saved == module(algo):
        return
    fits = [a for a in ALGORITHMS if module(a) == saved]
    hint = f": name it {' or '.join(f'{a}:{path}' for a in fits)}" if fits else ""
    raise ValueError(f"{path} is not a {algo} model (its policy is from {saved}){hint}")


class TrainedPolicy:
    """An SB3 model plus the ``VecNormalize`` statistics it was trained with.

    ``predict`` normalises raw environment observations with SB3's own
    ``VecNormalize.normalize_obs`` (when statistics were saved) and returns the model's
    action.
    """

    def __init__(self, model: Any, normalization: Any = None, name: str | None = None) -> None:
        self.model = model
        self.normalization = normalization
        self.name = name or type(model).__name__
        #: the last observations of each environment's episode, when the model was
        #: trained on a frame stack (``VecFrameStack``): oldest first, as SB3 stacks them
        self._frames: EpisodeStates[NDArray[np.float32]] | None = None
        #: the grid of the visit summary the model was trained with (``visit_summary``
        #: in its config, saved with the model), or ``None``
        cells = getattr(model, "visit_summary_cells", None)
        self.visit_cells = None if cells is None else check_cells(cells)
        self.visit_min_visits = int(getattr(model, "visit_summary_min_visits", MIN_VISITS))
        self._visits: EpisodeStates[VisitMemory] | None = None
        #: the decision length the model was trained at (saved with it; a model saved
        #: before it was recorded trained at the envs' default, :data:`UNRECORDED_DECISION_S`)
        decision = getattr(model, "env_decision_s", None)
        #: whether the model recorded it (``False``: taken as the default)
        self.decision_recorded = decision is not None
        self.trained_decision_s = UNRECORDED_DECISION_S if decision is None else float(decision)
        #: set by :meth:`for_env`: the env's decisions per model decision, and the
        #: observation entries averaged over them
        self.hold = 1
        self._averaged: NDArray[np.intp] = np.zeros(0, np.intp)
        self._held: EpisodeStates[_Held] | None = None
        #: the scale of the probe policy's opening (:mod:`rehab_gym.agents.probe_residual`)
        #: for a model trained with ``residual_center: probe``, else ``None``; the
        #: opening itself is built for an env by :meth:`for_env`
        scale = getattr(model, "probe_lead_in_scale", None)
        self.lead_in_scale = None if scale is None else float(scale)
        self._lead_in: Any = None
        #: the residual map the model was trained with (``residual_center`` in its
        #: config, saved with the model): applied to every action it decides
        reference = getattr(model, "residual_reference", None)
        self.residual = (
            None
            if reference is None
            else ResidualMap(reference, float(getattr(model, "residual_scale", DEFAULT_SCALE)))
        )

    def for_env(self, env: Any) -> TrainedPolicy:
        """Set this policy to play in ``env`` (bare, wrapped or vectorised, either
        version) and return it. A model trained at longer decisions than ``env``'s (its
        config's ``env.decision_s``, saved with the model) then decides every ``hold`` of
        the env's decisions and holds its action between them. Each of its decisions
        sees the observation the trained env would have shown: the EMG channels and
        N_EMG, interval means, averaged over the ``hold`` intervals (each a mean of as
        many samples); every other entry as of the last. A model trained at the env's
        own decisions plays as it does without this. ``ValueError`` if the model's
        decision is shorter than the env's, or not a whole number of them."""
        from rehab_gym.agents.episodes import as_action_map

        ratio = self.trained_decision_s / as_action_map(env).decision_s
        hold = round(ratio)
        if hold < 1 or abs(ratio - hold) > 1e-6:
            trained = f"was trained at decisions of {self.trained_decision_s} s"
            if not self.decision_recorded:
                trained = (
                    f"records no decision length (env_decision_s), so it counts as trained at "
                    f"decisions of {self.trained_decision_s} s (if it was not, set "
                    "model.env_decision_s and save it again)"
                )
            raise ValueError(
                f"{self.name} {trained}, which is not a whole number of this environment's "
                f"{as_action_map(env).decision_s} s"
            )
        self.hold = hold
        if self.lead_in_scale is not None:
            from rehab_gym.agents.probe_residual import ProbeLeadIn

            self._lead_in = ProbeLeadIn(env, self.lead_in_scale)
        if hold > 1 and self._lead_in is not None:
            raise ValueError(
                f"{self.name} opens with the probe policy: play it at its own decisions"
            )
        if hold > 1:
            fields = _obs_fields(env)
            self._averaged = np.array(
                [i for i, (name, _) in enumerate(fields) if name == "n_emg" or _is_channel(name)],
                np.intp,
            )
        self._held = None
        return self

    def frame_stack(self, obs_dim: int) -> int:
        """How many observations of ``obs_dim`` entries (the environment's, before any
        visit summary) the model takes side by side."""
        if self.visit_cells is not None:
            obs_dim += 2 * math.prod(self.visit_cells) + 4
        if self.lead_in_scale is not None:
            from rehab_gym.agents.probe_residual import N_EXTRA

            obs_dim += N_EXTRA
        dim = int(self.model.observation_space.shape[0])
        if dim % obs_dim:
            raise ValueError(
                f"{self.name} takes observations of {dim} entries, not a stack of {obs_dim}"
            )
        return dim // obs_dim

    @property
    def obs_rms(self) -> Any:
        """The observation running mean and variance, or ``None`` without normalisation."""
        return None if self.normalization is None else self.normalization.obs_rms

    @classmethod
    def load(cls, algo: str, path: Path) -> TrainedPolicy:
        model_cls = algorithm_class(algo)
        if not path.exists():
            raise ValueError(f"no model file {path}")
        if not path.is_file():
            raise ValueError(f"model {path} is not a file")
        check_algorithm_of(algo, path)
        try:
            model = model_cls.load(str(path), device="cpu")
        except (AttributeError, KeyError, TypeError, EOFError, pickle.UnpicklingError) as exc:
            raise ValueError(
                f"{path} could not be loaded as a {algo} model ({type(exc).__name__}: {exc})"
            ) from None
        stats = path.with_name(path.stem + "_vecnormalize.pkl")
        normalization = None
        if stats.exists():
            with stats.open("rb") as fh:
                normalization = pickle.load(fh)
        return cls(model, normalization, name=trained_name(algo, path))

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        raw = np.asarray(observation)
        if self.hold > 1:
            decide, held, raw = self._coarse(raw, episode_start)
            if not decide:
                return held, state
        k = self.frame_stack(raw.shape[-1])
        obs = (
            raw.astype(np.float32)
            if self.visit_cells is None
            else self._with_visits(raw, episode_start)
        )
        if self.lead_in_scale is not None:
            if self._lead_in is None:
                raise ValueError(
                    f"{self.name} opens each session with the probe policy: set it to its "
                    "environment first (for_env(env))"
                )
            obs = self._lead_in.observe(raw, episode_start)
        rms = self.obs_rms
        # statistics of the stacked observations: VecNormalize(VecFrameStack(env)), as
        # off-policy training orders them; otherwise VecFrameStack(VecNormalize(env))
        stacked_stats = k > 1 and rms is not None and rms.mean.shape[-1] == k * obs.shape[-1]
        if self.normalization is not None and not stacked_stats:
            obs = self.normalization.normalize_obs(obs)
        if k > 1:
            obs = self._stacked(raw, obs, k, episode_start)
            if stacked_stats:
                obs = self.normalization.normalize_obs(obs)
        actions, state = self.model.predict(obs, state, episode_start, deterministic)
        if self.residual is not None:
            actions = self.residual(actions)
        if self._lead_in is not None:
            actions = self._lead_in.act(actions)
        self._remember(actions)
        return actions, state

    def _coarse(
        self, raw: NDArray[Any], episode_start: Any
    ) -> tuple[bool, NDArray[np.float32], NDArray[Any]]:
        """Whether the model decides now, the actions held otherwise, and the
        observation its decision sees (:meth:`for_env`). The environments of a batch
        must be in step (every vector env of equal sessions is)."""
        if self._held is None:
            self._held = EpisodeStates(_Held, 1.0)
        rows, episodes, single = self._held.step(raw, episode_start)
        phases = {held.steps % self.hold for held, _ in episodes}
        if len(phases) > 1:
            raise ValueError(
                f"{self.name} decides every {self.hold} decisions of this environment, and the "
                "environments of this batch are not in step; play them one by one"
            )
        for row, (held, _) in zip(rows, episodes, strict=True):
            held.rows.append(row)
            held.steps += 1
        if phases != {0}:
            actions = np.stack([held.action for held, _ in episodes])
            return False, (actions[0] if single else actions), raw
        seen = rows.copy()
        for i, (held, _) in enumerate(episodes):
            window = np.stack(held.rows[-self.hold :])  # a reset's observation alone at the start
            seen[i, self._averaged] = window[:, self._averaged].mean(axis=0)
            held.rows = []
        return True, np.zeros(0, np.float32), (seen[0] if single else seen).astype(raw.dtype)

    def _remember(self, actions: Any) -> None:
        """The actions just decided, held until the next decision."""
        if self._held is not None and self.hold > 1:
            rows = np.atleast_2d(np.asarray(actions))
            for row, held in zip(rows, self._held.states, strict=True):
                held.action = row.copy()

    def _with_visits(self, raw: NDArray[Any], episode_start: Any) -> NDArray[np.float32]:
        """The observations with each episode's visit summary appended, as
        ``VecVisitSummary`` gave them in training. The memory reads the entries both
        versions share (:mod:`rehab_gym.agents.episodes`): the commanded centre, the
        interval's N_EMG and the session time."""
        dim = raw.shape[-1]
        if self._visits is None:
            fields = [(f"entry_{i}", 1.0) for i in range(dim)]
            for axis, i in zip("xyz", range(dim)[CENTER], strict=True):
                fields[i] = (f"center_{axis}", 1.0)
            fields[dim + N_EMG], fields[dim + TIME] = ("n_emg", 1.0), ("time", 1.0)
            cells, least = self.visit_cells, self.visit_min_visits
            self._visits = EpisodeStates(lambda: VisitMemory(fields, 1, cells, least), 1.0)
        rows, episodes, single = self._visits.step(raw, episode_start)
        out = np.stack(
            [memory.observe(row[None])[0] for row, (memory, _) in zip(rows, episodes, strict=True)]
        )
        return out[0] if single else out

    def _stacked(
        self, raw: NDArray[Any], obs: NDArray[np.float32], k: int, episode_start: Any
    ) -> NDArray[np.float32]:
        """``VecFrameStack``'s view: each episode starts from zeros, the newest last.
        Episodes begin at ``episode_start`` or, without it, at the observation's session
        time 0 (:class:`~rehab_gym.agents.episodes.EpisodeStates`)."""
        if self._frames is None:
            dim = obs.shape[-1]
            self._frames = EpisodeStates(lambda: np.zeros((k, dim), np.float32), 1.0)
        _, episodes, single = self._frames.step(raw, episode_start)
        rows = np.atleast_2d(obs)
        out = np.empty((rows.shape[0], k * rows.shape[1]), np.float32)
        for i, (frames, _) in enumerate(episodes):
            frames[:-1] = frames[1:].copy()
            frames[-1] = rows[i]
            out[i] = frames.ravel()
        return out[0] if single else out


class _Held:
    """One episode's decisions in coarse play (:meth:`TrainedPolicy.for_env`)."""

    def __init__(self) -> None:
        self.steps = 0
        self.rows: list[NDArray[Any]] = []
        self.action: NDArray[Any] = np.zeros(0, np.float32)


def _is_channel(name: str) -> bool:
    """An EMG channel's entry (``emg_0`` .. ``emg_7``), not a validity flag."""
    return name.startswith("emg_") and name[4:].isdigit()


def _obs_fields(env: Any) -> tuple[tuple[str, float], ...]:
    """The observation layout of a RehabCircle env: bare, wrapped or vectorised (its
    first environment's), before any observation wrapper."""
    fields = getattr(getattr(env, "unwrapped", env), "obs_fields", None)
    if fields is None and hasattr(env, "get_attr"):
        fields = env.get_attr("obs_fields")
        fields = fields[0] if isinstance(fields, list | tuple) else fields
    if fields is None:
        raise TypeError(
            f"a model trained at longer decisions plays in a RehabCircle environment (bare, "
            f"wrapped or vectorised), which names its observation entries; got {type(env).__name__}"
        )
    return tuple(fields)
