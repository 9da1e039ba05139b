"""Train a stable-baselines3 agent on ``RehabCircle-v0`` or ``-v1`` from a YAML configuration.

The ``n_envs`` training environments run batched by default (one process, their
compiled intervals on threads: :class:`rehab_gym.agents.vec_env.BatchedVecEnv`), with
the same transitions as SB3's ``DummyVecEnv`` for the same seed. Training patients
come from the ``train`` set; periodic evaluation runs on the ``validation`` set (never
``test``): every evaluation runs ``eval_sessions_per_patient`` sessions of *each*
validation patient, the same sessions (seeds) every time, so the best model is chosen by
its policy and not by which patients or noise an evaluation happened to draw. Training
has observation normalisation (``VecNormalize``), checkpoints, TensorBoard logs and a
progress bar. The output folder holds ``model.zip``,
``model_vecnormalize.pkl``, ``best/`` (with ``best.json``: the step and reward of the
best model), ``checkpoints/``, ``eval/evaluations.npz``, the config and
``training.json`` (time taken, steps, command, versions), and ``run_config.json`` (the
settings the run started with). A fresh run in a folder that holds an earlier run
moves that run's checkpoints to ``checkpoints.previous-N/`` first.

Every model, statistics file and record is written atomically, so a run killed at any
moment resumes (``--resume``) from its latest complete checkpoint, keeping its
evaluations up to that step and its best model until a better one is found, and, for
an off-policy algorithm, the replay buffer saved with the newest checkpoint. A resume
may train for longer or run its environments another way (``vec_env``); any other
change of the config is refused (:func:`check_resume`), since the checkpoint's model,
statistics and evaluations belong to the run's own settings.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import time
import warnings
import zipfile
from dataclasses import MISSING, asdict, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from rehab_gym.agents.config import TrainConfig
from rehab_gym.agents.threads import one_thread
from rehab_gym.agents.trained import algorithm_class, policy_name
from rehab_gym.io_utils import atomic_open, atomic_write_text

#: the algorithms that learn from a replay buffer
OFF_POLICY = ("sac", "td3", "tqc")
#: the settings a run was started with, in its folder (what ``--resume`` checks)
RUN_CONFIG = "run_config.json"
#: the config keys a resumed run may change: how long it trains, and how its
#: environments run (every kind plays the same transitions)
RESUMABLE_CHANGES = ("total_timesteps", "vec_env")


#: what ``train`` hands the algorithm itself, never a config's ``hyperparameters``
SET_BY_TRAIN = ("policy", "env", "seed", "verbose", "device", "tensorboard_log", "policy_kwargs")


def check_algorithm_arguments(cfg: TrainConfig) -> None:
    """Refuse, before a run touches its folder, what the config's algorithm would refuse
    once built: a ``hyperparameters`` or ``policy_kwargs`` key it does not take, and a
    value it refuses (the algorithm is built once, on a stand-in environment of the
    same kind of spaces). Raises ``ValueError`` naming the config key."""
    import copy
    import inspect

    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    algo_cls = algorithm_class(cfg.algo)
    takes = set(inspect.signature(algo_cls.__init__).parameters) - {"self", "_init_setup_model"}
    for key in cfg.hyperparameters:
        if key in SET_BY_TRAIN:
            raise ValueError(
                f"config key 'hyperparameters.{key}' is set by rehab-gym train itself"
                + (" (use the config's seed)" if key == "seed" else "")
            )
        if key not in takes:
            allowed = ", ".join(sorted(takes - set(SET_BY_TRAIN)))
            raise ValueError(
                f"config key 'hyperparameters.{key}' is not an argument of "
                f"{algo_cls.__name__}; allowed: {allowed}"
            )
    policy_cls = algo_cls.policy_aliases[policy_name(cfg.algo)]
    policy_takes = set(inspect.signature(policy_cls.__init__).parameters) - {
        "self", "observation_space", "action_space", "lr_schedule",
    }  # fmt: skip
    for key in cfg.policy_kwargs:
        if key not in policy_takes:
            raise ValueError(
                f"config key 'policy_kwargs.{key}' is not an argument of "
                f"{policy_cls.__name__}; allowed: {', '.join(sorted(policy_takes))}"
            )

    class StandIn(gym.Env):  # type: ignore[misc]
        observation_space = gym.spaces.Box(-10.0, 10.0, (24,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. a batch size that does not divide
            # copies: SB3 writes into the dicts it is given (the off-policy algorithms
            # add use_sde to policy_kwargs), and the config is recorded and compared as
            # the YAML has it
            algo_cls(
                policy_name(cfg.algo), DummyVecEnv([StandIn] * cfg.n_envs), device="cpu",
                policy_kwargs=copy.deepcopy(cfg.policy_kwargs) or None,
                **copy.deepcopy(cfg.algo_hyperparameters()),
            )  # fmt: skip
    except (AssertionError, TypeError, ValueError) as exc:
        raise ValueError(
            f"config {cfg.name}: {algo_cls.__name__} refuses its hyperparameters or "
            f"policy_kwargs: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
        ) from None


def env_class(env_id: str):  # type: ignore[no-untyped-def]
    """The environment class a config's ``env_id`` names."""
    import importlib

    from rehab_gym.agents.config import ENV_CLASSES

    module, name = ENV_CLASSES[env_id].split(":")
    return getattr(importlib.import_module(module), name)


def _make_env(env_id: str, patients: str, env_kwargs: dict[str, Any], seed: int, rank: int):  # type: ignore[no-untyped-def]
    def thunk():  # type: ignore[no-untyped-def]
        from stable_baselines3.common.monitor import Monitor

        env = Monitor(env_class(env_id)(patients=patients, **env_kwargs))
        env.reset(seed=seed + rank)
        return env

    return thunk


def _vec_env(cfg: TrainConfig, patients: str, n: int, seed: int, training: bool, kind: str):  # type: ignore[no-untyped-def]
    """``n`` environments run as ``kind`` (a config's ``vec_env``); every kind gives the
    same transitions for the same seeds (SB3 seeds them at the first reset)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from rehab_gym.agents.vec_env import BatchedVecEnv

    if kind == "batched":
        venv = BatchedVecEnv.make(env_class(cfg.env_id), n, patients=patients, **cfg.env)
        venv.seed(seed)
        venv.reset()  # as each single environment is reset once when it is built (below)
    else:
        fns = [_make_env(cfg.env_id, patients, cfg.env, seed, i) for i in range(n)]
        venv = SubprocVecEnv(fns) if n > 1 and kind == "subproc" else DummyVecEnv(fns)
    if cfg.reward == "ground_truth":
        from rehab_gym.agents.ground_truth_reward import VecGroundTruthReward

        venv = VecGroundTruthReward(venv, _gaps(cfg, patients), "map")
    return _wrap(cfg, venv, training)


def _gaps(cfg: TrainConfig, patients: str) -> dict[str, Any]:
    """The ground-truth reward's effort maps of ``patients`` (``reward: ground_truth``),
    at the config's radius and angular speed."""
    from rehab_gym.agents.ground_truth_reward import patient_gaps
    from rehab_gym.oracle import PRESCRIBED_OMEGA, PRESCRIBED_RADIUS_M

    return patient_gaps(
        patients, radius=float(cfg.env.get("prescribed_radius", PRESCRIBED_RADIUS_M)),
        omega=float(cfg.env.get("omega", PRESCRIBED_OMEGA)),
    )  # fmt: skip


def normalize_outside_stack(cfg: TrainConfig) -> bool:
    """Whether ``VecNormalize`` goes outside ``VecFrameStack``: for the off-policy
    algorithms, which store ``VecNormalize.get_original_obs()`` in their replay buffer,
    so those must be the stacked observations. On-policy ones stack the normalised
    observations, as RL Zoo orders the two wrappers."""
    return cfg.frame_stack > 1 and cfg.algo in OFF_POLICY


def _wrap(cfg: TrainConfig, venv: Any, training: bool) -> Any:
    """The residual action (with ``residual_center``), the visit summary (with
    ``visit_summary``: inside the rest, so it is normalised too), ``VecNormalize``
    (with ``normalize``) and ``VecFrameStack`` (``frame_stack`` > 1), the last two in the
    order :func:`normalize_outside_stack` says."""
    from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

    from rehab_gym.agents.vec_env import VecResidualAction, VecVisitSummary
    from rehab_gym.wrappers.residual_action import ResidualMap

    center = cfg.residual_center_m()
    if center is not None:
        venv = VecResidualAction(venv, ResidualMap.of_circle(venv, center, cfg.residual_scale))
    if cfg.probe_lead_in:
        from rehab_gym.agents.probe_residual import VecProbeLeadIn

        venv = VecProbeLeadIn(venv, cfg.residual_scale)
    if cfg.visit_cells is not None:
        venv = VecVisitSummary(venv, cfg.visit_cells, cfg.visit_min_visits)
    outside = normalize_outside_stack(cfg)
    if cfg.frame_stack > 1 and outside:
        venv = VecFrameStack(venv, cfg.frame_stack)
    if cfg.normalize:
        venv = VecNormalize(
            venv, norm_obs=True, norm_reward=training, clip_obs=10.0, training=training
        )
    if cfg.frame_stack > 1 and not outside:
        venv = VecFrameStack(venv, cfg.frame_stack)
    return venv


def _residual_of(venv: Any) -> Any:
    """The :class:`~rehab_gym.wrappers.residual_action.ResidualMap` of the
    ``VecResidualAction`` inside ``venv``'s wrappers, or ``None``."""
    from rehab_gym.agents.vec_env import VecResidualAction

    while venv is not None:
        if isinstance(venv, VecResidualAction):
            return venv.residual
        venv = getattr(venv, "venv", None)
    return None


def eval_env(cfg: TrainConfig):  # type: ignore[no-untyped-def]
    """The evaluation sessions: one environment per ``eval_patients`` patient, in the
    set's order (with ``vec_env: batched``, a
    :class:`~rehab_gym.agents.vec_env.BatchedVecEnv` of them, their intervals on threads;
    otherwise SB3's ``DummyVecEnv`` of ``Monitor``-wrapped environments, the same
    sessions one after the other; with
    ``normalize``, a ``VecNormalize`` that neither updates nor normalises rewards; with
    ``reward: ground_truth``, each session scored by its intervals' ground-truth effort,
    :class:`~rehab_gym.agents.ground_truth_reward.VecGroundTruthReward`)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rehab_gym.physiology.patient import resolve_patients

    cls = env_class(cfg.env_id)
    ids = [p.patient_id for p in resolve_patients(cfg.eval_patients)]
    if cfg.vec_env == "batched":  # the same sessions as DummyVecEnv's, on threads
        from rehab_gym.agents.vec_env import BatchedVecEnv
        from rehab_gym.envs.vector import RehabCircleVectorEnv, available_cores

        # as many threads as training's sessions (what a Ray task reserves for a seed)
        batch = RehabCircleVectorEnv.of_envs(
            [cls(patients=pid, **cfg.env) for pid in ids],
            threads=min(cfg.n_envs, available_cores()),
        )
        venv = BatchedVecEnv(batch)
    else:
        venv = DummyVecEnv(
            [lambda pid=pid: Monitor(cls(patients=pid, **cfg.env)) for pid in ids]  # type: ignore[misc]
        )
    if cfg.reward == "ground_truth":  # each session scored by its own ground-truth effort
        from rehab_gym.agents.ground_truth_reward import VecGroundTruthReward

        venv = VecGroundTruthReward(venv, _gaps(cfg, cfg.eval_patients), "session")
    return _wrap(cfg, venv, training=False)


def eval_seed(cfg: TrainConfig) -> int:
    """The seed of every evaluation's sessions (patient ``i`` of the set: this + ``i``)."""
    return cfg.seed + 10_000


def _same_sessions_evaluation(
    seed: int, at_start: bool = False, resumed_at: int | None = None, **kwargs: Any
):  # type: ignore[no-untyped-def]
    """SB3's ``EvalCallback``, re-seeding its sessions before every evaluation; with
    ``at_start``, the policy is also evaluated before its first update (a candidate for
    the best model like any other). Its record (``evaluations.npz``) is written
    atomically. A run resumed from the checkpoint at ``resumed_at`` steps keeps the
    record's evaluations up to that step (later ones were of the policy the kill lost)
    and the best reward of the model in ``best/`` (``best.json``), so that only a better
    model replaces it."""
    from stable_baselines3.common.callbacks import EvalCallback

    class SameSessionsEvalCallback(EvalCallback):  # type: ignore[misc]
        def __init__(self, **kw: Any) -> None:
            super().__init__(**kw)
            # SB3 writes its record beside the real one, which it then replaces
            self.record = self.log_path
            if self.log_path is not None:
                self.log_path = os.path.join(os.path.dirname(self.log_path), ".partial")

        def _on_training_start(self) -> None:
            super()._on_training_start()
            if at_start and self.eval_freq > 0:
                self._on_step()  # n_calls is 0 here, a multiple of any eval_freq

        def _init_callback(self) -> None:
            # the sessions may run on another kind of vec env than training's (one env per
            # patient; batched or a DummyVecEnv): the same transitions
            # (tests/test_vector_env.py), so SB3's warning that the two are of different
            # types says nothing here
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", "Training and eval env are not of the same")
                super()._init_callback()
            if resumed_at is not None:
                self._restore(resumed_at)

        def _restore(self, steps: int) -> None:
            record = None if self.record is None else Path(self.record + ".npz")
            if record is not None and record.exists():
                with np.load(record) as old:
                    keep = np.asarray(old["timesteps"]) <= steps
                    self.evaluations_timesteps = old["timesteps"][keep].tolist()
                    self.evaluations_results = old["results"][keep].tolist()
                    self.evaluations_length = old["ep_lengths"][keep].tolist()
                    if "successes" in old:
                        self.evaluations_successes = old["successes"][keep].tolist()
            best = _best_record(self.callback_on_new_best)
            if best is not None:
                self.best_mean_reward = best["mean_reward"]

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.seed(seed)  # applies at the evaluation's first reset
            go_on = bool(super()._on_step())
            partial = None if self.log_path is None else Path(self.log_path + ".npz")
            if partial is not None and partial.exists():
                os.replace(partial, self.record + ".npz")
            return go_on

    return SameSessionsEvalCallback(**kwargs)


def _save_best(folder: Path, normalize: bool):  # type: ignore[no-untyped-def]
    """The callback on a new best model: it saves the model (``best_model.zip``), its
    VecNormalize statistics with ``normalize``, and then ``best.json`` (its step and
    reward), each atomically."""
    from stable_baselines3.common.callbacks import BaseCallback

    class SaveBest(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.folder = folder

        def _on_step(self) -> bool:
            stats = folder / "best_model_vecnormalize.pkl" if normalize else None
            _save_atomically(self.model, folder / "best_model.zip", with_stats=stats)
            best = {"timesteps": int(self.model.num_timesteps),
                    "mean_reward": float(self.parent.best_mean_reward)}  # fmt: skip
            atomic_write_text(folder / "best.json", json.dumps(best))
            return True

    return SaveBest()


def _best_record(callback: Any) -> dict[str, Any] | None:
    """The best model's ``best.json``, when it and the model are in the callback's
    folder."""
    folder = getattr(callback, "folder", None)
    if folder is None or not (folder / "best_model.zip").exists():
        return None
    path = folder / "best.json"
    return json.loads(path.read_text()) if path.exists() else None


def _stats_of(ckpt: Path) -> Path:
    """The VecNormalize statistics saved with checkpoint ``ckpt``."""
    return ckpt.with_name(ckpt.stem.replace("model_", "model_vecnormalize_") + ".pkl")


#: a temporary file of :func:`rehab_gym.io_utils.atomic_open`: ``.<name>.<12 hex>.tmp``
_PARTIAL = re.compile(r"\..+\.[0-9a-f]{12}\.tmp")


def _remove_partial_writes(out: Path) -> list[str]:
    """Remove the temporary files a run killed while saving left in ``out`` (its model,
    statistics, buffer or record half-written; the complete file beside each is the one
    before) and return their paths. Other files are kept. Nothing else may be writing
    to ``out`` meanwhile (a resume of a run that still goes on is not one)."""
    removed = []
    for path in sorted(out.rglob(".*.tmp")):
        if path.is_file() and _PARTIAL.fullmatch(path.name):
            path.unlink()
            removed.append(str(path))
    return removed


def _buffer_of(ckpt: Path) -> Path:
    """The replay buffer saved with checkpoint ``ckpt`` (off-policy algorithms)."""
    return ckpt.with_name(ckpt.stem.replace("model_", "model_replay_buffer_") + ".pkl")


def _steps(ckpt: Path) -> int:
    """The step count in a checkpoint's name (``model_<steps>_steps.zip``)."""
    return int(ckpt.stem.split("_")[-2])


def checkpoints(folder: Path) -> list[Path]:
    """The checkpoints in ``folder/checkpoints``, oldest first (by step count)."""
    return sorted((folder / "checkpoints").glob("model_*_steps.zip"), key=_steps)


def _readable(ckpt: Path) -> bool:
    """Whether ``ckpt`` is a whole SB3 archive: its members, each with the right
    checksum (a cut-short file can still look like a zip, by the torch archive inside)."""
    try:
        with zipfile.ZipFile(ckpt) as archive:
            return "data" in archive.namelist() and archive.testzip() is None
    except (zipfile.BadZipFile, OSError, EOFError):
        return False


def latest_checkpoint(folder: Path, *, need_stats: bool = False) -> Path | None:
    """The newest complete checkpoint in ``folder/checkpoints``, if any: a whole archive
    (:func:`_readable`) and, with ``need_stats``, its VecNormalize statistics beside it.
    This project writes both atomically (the statistics first); an incomplete one, from
    an older run or a full disk, is passed over for the one before it."""
    for ckpt in reversed(checkpoints(folder)):
        if (not need_stats or _stats_of(ckpt).exists()) and _readable(ckpt):
            return ckpt
    return None


def _save_atomically(model: Any, path: Path, *, with_stats: Path | None = None) -> None:
    """Save ``model`` to ``path`` so that the file appears only complete; with
    ``with_stats``, its training env's VecNormalize statistics go there first, so a
    model on disk always has its statistics."""
    import pickle

    path.parent.mkdir(parents=True, exist_ok=True)
    norm = model.get_vec_normalize_env() if with_stats is not None else None
    if norm is not None:
        with atomic_open(with_stats) as fh:  # what VecNormalize.save writes
            pickle.dump(norm, fh)
    with atomic_open(path) as fh:
        model.save(fh)


def _atomic_checkpoints(every: int, folder: Path, normalize: bool, replay: bool = False):  # type: ignore[no-untyped-def]
    """SB3's ``CheckpointCallback`` (its file names), with every file written atomically
    and the statistics (and, with ``replay``, the replay buffer) before the model: a run
    killed while saving leaves its previous checkpoint as the latest complete one. Only
    the newest checkpoint keeps its replay buffer (a buffer can be far larger than the
    model); the older ones are removed once the new model is written."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    class AtomicCheckpoint(CheckpointCallback):  # type: ignore[misc]
        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                path = Path(self._checkpoint_path(extension="zip"))
                stats = Path(self._checkpoint_path("vecnormalize_", extension="pkl"))
                buffer = _buffer_of(path)
                if replay:
                    with atomic_open(buffer) as fh:
                        self.model.save_replay_buffer(fh)
                _save_atomically(self.model, path, with_stats=stats if normalize else None)
                if replay:  # the older checkpoints' buffers, now that this one is whole
                    for old in path.parent.glob("model_replay_buffer_*_steps.pkl"):
                        if old != buffer:
                            old.unlink()
            return True

    return AtomicCheckpoint(every, str(folder), name_prefix="model", save_vecnormalize=normalize)


def _progress(total: int):  # type: ignore[no-untyped-def]
    """A callback that counts the decisions trained on :func:`rehab_gym.progress.progress`'s
    bar: on stderr, and only when stderr is a terminal. (SB3's own bar draws with rich on
    stdout, where ``train --json`` keeps its JSON and logs their tables.)"""
    import contextlib

    from stable_baselines3.common.callbacks import BaseCallback

    from rehab_gym.progress import progress

    class Progress(BaseCallback):  # type: ignore[misc]
        def _on_training_start(self) -> None:
            self._open = contextlib.ExitStack()
            self._bar = self._open.enter_context(progress(total, "training", unit="decision"))

        def _on_step(self) -> bool:
            self._bar.advance(None, self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self._open.close()

    return Progress()


def _settings(cfg: TrainConfig) -> dict[str, Any]:
    """The config as its JSON record has it (tuples as lists)."""
    return dict(json.loads(json.dumps(asdict(cfg))))


def _defaults() -> dict[str, Any]:
    """The config keys that have defaults, at their defaults (as their JSON record has
    them)."""
    out: dict[str, Any] = {}
    for f in fields(TrainConfig):
        if f.default is not MISSING:
            out[f.name] = f.default
        elif f.default_factory is not MISSING:
            out[f.name] = f.default_factory()
    return dict(json.loads(json.dumps(out)))


def _said(value: Any) -> str:
    """A setting as a message shows it: its JSON, keys sorted."""
    return json.dumps(value, sort_keys=True)


def _move_earlier_checkpoints(out: Path) -> str | None:
    """Before a fresh run (not a resume) in ``out``: the checkpoints an earlier run left
    there moved to ``checkpoints.previous-N`` (the first N free), so that a later
    ``--resume`` finds only this run's, and none of the earlier run's is lost. The
    folder moved to (``None`` if there was nothing to move)."""
    folder = out / "checkpoints"
    if not folder.is_dir() or not any(folder.iterdir()):
        return None
    n = 1
    while (out / f"checkpoints.previous-{n}").exists():
        n += 1
    target = out / f"checkpoints.previous-{n}"
    folder.rename(target)
    return str(target)


def check_resume(cfg: TrainConfig, out: Path) -> None:
    """Refuse to resume the run in ``out`` with a config that would train another model
    from its checkpoints: any key but :data:`RESUMABLE_CHANGES` different from the run's
    own (its :data:`RUN_CONFIG`; a key the record lacks, from a run started before the
    key existed, counts at its default). A folder from before that record is checked
    by its checkpoints: statistics beside them mean a normalised run. Nothing to resume (no
    checkpoint) passes: the run starts afresh."""
    if not checkpoints(out):
        return
    record = out / RUN_CONFIG
    if not record.exists():
        if not cfg.normalize and any(_stats_of(c).exists() for c in checkpoints(out)):
            raise ValueError(
                f"cannot resume the run in {out}: its checkpoints have normalisation "
                "statistics and this config has normalize: false; resume with the run's "
                "own config, or train into another folder"
            )
        return
    # a key the record lacks (a run started before the key existed) ran at its default
    ran = {**_defaults(), **json.loads(record.read_text("utf-8"))}
    now = _settings(cfg)
    differ = [
        k for k in sorted(set(ran) | set(now))
        if k not in RESUMABLE_CHANGES and ran.get(k) != now.get(k)
    ]  # fmt: skip
    if differ:
        said = "; ".join(f"{k}: {_said(ran.get(k))} there, {_said(now.get(k))} here"
                         for k in differ)  # fmt: skip
        raise ValueError(
            f"cannot resume the run in {out} with another config ({said}); resume with "
            f"its own settings ({record}; only {' and '.join(RESUMABLE_CHANGES)} may "
            "change), or train into another folder"
        )


def train(
    cfg: TrainConfig,
    out: Path,
    *,
    resume: bool = False,
    progress_bar: bool = True,
    verbose: int = 1,
) -> dict[str, Any]:
    """Train ``cfg`` into ``out`` (the module docstring); ``verbose=1`` prints SB3's
    evaluation lines on stdout, 0 nothing. Returns the ``training.json`` record."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

    algo_cls = algorithm_class(cfg.algo)
    check_algorithm_arguments(cfg)  # before the folder is touched
    out.mkdir(parents=True, exist_ok=True)
    if resume:
        check_resume(cfg, out)
    removed = _remove_partial_writes(out) if resume else []
    previous = None if resume else _move_earlier_checkpoints(out)
    if previous is not None and verbose:
        print(
            f"rehab_gym: a fresh run in {out}: the earlier run's checkpoints moved to "
            f"{previous} (--resume continues a run instead)",
            file=sys.stderr,
            flush=True,
        )
    venv = _vec_env(cfg, cfg.train_patients, cfg.n_envs, cfg.seed, True, cfg.vec_env)
    evaluation_env = eval_env(cfg)
    ckpt = latest_checkpoint(out, need_stats=cfg.normalize) if resume else None
    # the incomplete checkpoints newer than the one resumed from (a kill while saving)
    passed_over = [
        str(c) for c in checkpoints(out) if resume and (ckpt is None or _steps(c) > _steps(ckpt))
    ]  # fmt: skip
    done_steps = 0
    #: whether a resumed off-policy run got its replay buffer back (None otherwise)
    replay_restored: bool | None = None
    if ckpt is not None:
        model = algo_cls.load(str(ckpt), env=venv, device="cpu")
        stats = _stats_of(ckpt)
        if cfg.normalize and stats.exists():
            norm = model.get_vec_normalize_env()
            venv = VecNormalize.load(str(stats), norm.venv)
            if cfg.frame_stack > 1 and not normalize_outside_stack(cfg):
                venv = VecFrameStack(venv, cfg.frame_stack)
            model.set_env(venv)
        done_steps = model.num_timesteps
        if cfg.algo in OFF_POLICY:
            buffer = _buffer_of(ckpt)
            replay_restored = buffer.exists()
            if replay_restored:
                model.load_replay_buffer(str(buffer))
            else:
                warnings.warn(
                    f"{ckpt} has no replay buffer beside it (a checkpoint older than the "
                    "newest, or from an earlier release): the run goes on learning from an "
                    "empty buffer",
                    UserWarning,
                    stacklevel=2,
                )
    else:
        atomic_write_text(out / RUN_CONFIG, json.dumps(_settings(cfg), indent=1))
        model = algo_cls(
            policy_name(cfg.algo),
            venv,
            seed=cfg.seed,
            verbose=0,
            device="cpu",
            tensorboard_log=str(out / "tensorboard"),
            policy_kwargs=cfg.policy_kwargs or None,
            **cfg.algo_hyperparameters(),
        )
        # saved with the model (SB3 keeps its attributes), so a loaded agent rebuilds
        # the summary from plain observations (rehab_gym.agents.trained)
        model.visit_summary_cells = None if cfg.visit_cells is None else list(cfg.visit_cells)
        model.visit_summary_min_visits = cfg.visit_min_visits
        # and the decision length, so that it can be played at the contest's own
        # (TrainedPolicy.for_env)
        model.env_decision_s = float(venv.get_attr("decision_s", indices=[0])[0])
        # and the residual's map, applied to every action the loaded model decides
        residual = _residual_of(venv)
        model.residual_reference = None if residual is None else residual.reference.tolist()
        model.residual_scale = None if residual is None else residual.scale
        # and the probe's opening, which the loaded model plays again
        model.probe_lead_in_scale = cfg.residual_scale if cfg.probe_lead_in else None
    every = max(1, cfg.checkpoint_freq // cfg.n_envs)
    validation_sessions = cfg.eval_sessions_per_patient * evaluation_env.num_envs
    evaluation = _same_sessions_evaluation(
        eval_seed(cfg), cfg.eval_at_start and ckpt is None, done_steps if ckpt else None,
        eval_env=evaluation_env, n_eval_episodes=validation_sessions,
        eval_freq=max(1, cfg.eval_freq // cfg.n_envs), log_path=str(out / "eval"),
        deterministic=True, callback_on_new_best=_save_best(out / "best", cfg.normalize),
        verbose=verbose,
    )  # fmt: skip
    remaining = cfg.total_timesteps - done_steps
    callbacks = CallbackList([
        _atomic_checkpoints(every, out / "checkpoints", cfg.normalize, cfg.algo in OFF_POLICY),
        evaluation,
        *([_progress(remaining)] if progress_bar else []),
    ])  # fmt: skip
    start = time.time()
    if remaining > 0:
        # torch on one thread: its idle pool would spin on the cores that the sessions
        # are stepped on between the policy's forward passes (agents/threads.py); every
        # vec_env, so that each kind learns the same weights
        with one_thread():
            model.learn(
                remaining,
                callback=callbacks,
                reset_num_timesteps=ckpt is None,
                tb_log_name=cfg.name,
            )
    wall = time.time() - start
    stats = out / "model_vecnormalize.pkl" if cfg.normalize else None
    _save_atomically(model, out / "model.zip", with_stats=stats)
    info = {
        "name": cfg.name,
        "algo": cfg.algo,
        "env_id": cfg.env_id,
        "seed": cfg.seed,
        "vec_env": cfg.vec_env,
        "total_timesteps": int(model.num_timesteps),
        "wall_time_s": wall,
        "validation_sessions": validation_sessions,
        # None when no evaluation ran (a run shorter than eval_freq)
        "best_validation_reward": (
            float(evaluation.best_mean_reward)
            if math.isfinite(evaluation.best_mean_reward)
            else None
        ),
        "resumed_from": str(ckpt) if ckpt else None,
        "replay_buffer_restored": replay_restored,
        "passed_over": passed_over,
        "removed_partial_writes": removed,
        "previous_checkpoints": previous,
        "command": " ".join(["rehab-gym", *sys.argv[1:]]) if sys.argv else None,
        "versions": {"stable_baselines3": sb3.__version__},
    }
    atomic_write_text(out / "training.json", json.dumps(info, indent=1))
    venv.close()
    evaluation_env.close()
    return info


def seed_run(cfg: TrainConfig, out: Path, seed: int) -> tuple[TrainConfig, Path]:
    """The config and folder of seed ``seed``'s run of ``cfg`` in ``out``
    (:func:`train_seeds`): ``cfg`` with its seed replaced, in ``out/seed_<seed>``."""
    return replace(cfg, seed=seed), out / f"seed_{seed}"


def _train_seed(args: tuple[TrainConfig, Path, int, bool]) -> dict[str, Any]:
    """One seed's run, in its own folder (a Ray task when the backend is Ray)."""
    cfg, out, seed, resume = args
    return train(*seed_run(cfg, out, seed), resume=resume, progress_bar=False, verbose=0)


def train_seeds(
    cfg: TrainConfig,
    out: Path,
    seeds: list[int],
    *,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
) -> list[dict[str, Any]]:
    """Train ``cfg`` once per seed, into ``out/seed_<s>``: one after the other here
    (``backend="local"``) or as Ray tasks (``"ray"``: a local Ray on 127.0.0.1 unless
    ``address`` names a cluster; each task asks for ``cfg.n_envs`` CPUs). Each run is
    :func:`train` with ``seed`` replaced, so both backends give the same models. Returns
    each run's ``training.json`` record, in the order of ``seeds``."""
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct and at least one, got {seeds}")
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    items = [(cfg, out, s, resume) for s in seeds]
    done = []

    def report(info: dict[str, Any]) -> None:
        done.append(info)
        print(
            f"rehab_gym: seed {info['seed']} trained ({len(done)}/{len(seeds)}, "
            f"{info['wall_time_s']:.0f} s)",
            file=sys.stderr,
            flush=True,
        )

    if backend == "local":
        for item in items:
            report(_train_seed(item))
        return done
    from rehab_gym.distributed import ray_map
    from rehab_gym.envs.vector import available_cores

    cores = available_cores()
    return ray_map(
        _train_seed, items, address=address, num_cpus=cores,
        task_cpus=min(cfg.n_envs, cores), on_result=report,
    )  # fmt: skip
