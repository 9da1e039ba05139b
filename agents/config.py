"""Training configurations: a YAML file, validated before anything runs."""

from __future__ import annotations

import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from rehab_gym.agents.registry import ALGORITHMS
from rehab_gym.physiology.patient import PATIENT_SETS
from rehab_gym.wrappers.residual_action import DEFAULT_SCALE
from rehab_gym.wrappers.visit_summary import CELLS, MIN_VISITS, check_cells

#: the environments a config may train on, and their classes
ENV_CLASSES = {
    "RehabCircle-v0": "rehab_gym.envs.rehab_circle_v0:RehabCircleEnv",
    "RehabCircle-v1": "rehab_gym.envs.rehab_circle_v1:RehabCircleV1Env",
}
#: keys of earlier configurations, and what replaced them
RENAMED = {
    "n_eval_episodes": "use 'eval_sessions_per_patient' (every evaluation runs each eval "
    "patient's sessions, the same ones every time)",
}
#: the values of the config key ``vec_env``
VEC_ENVS = ("batched", "subproc", "dummy")
#: the values of the config key ``reward``
REWARDS = ("observed", "ground_truth")
#: hyperparameters that may be a schedule, written as RL Zoo writes one: ``lin_<value>``
#: falls linearly from ``value`` at the start of training to 0 at its end; a constant is
#: a number, at least 0 for the learning rate and above 0 for the clip ranges (SB3's
#: ``clip_range_vf`` may also be ``null``: no clipping of the value function)
SCHEDULED = ("learning_rate", "clip_range", "clip_range_vf")
#: the prefix of a linear schedule's value
LINEAR = "lin_"
#: a linear schedule's value: the prefix, then a plain decimal number
_LINEAR_FORM = re.compile(
    re.escape(LINEAR) + r"([0-9]+\.?[0-9]*(?:[eE][+-]?[0-9]+)?|\.[0-9]+(?:[eE][+-]?[0-9]+)?)"
)


def _scheduled_error(key: str, value: Any, hint: str = "") -> ValueError:
    least = "a number of at least 0" if key == "learning_rate" else "a positive number"
    return ValueError(
        f"config key 'hyperparameters.{key}' must be {least} or a linear schedule "
        f"'{LINEAR}<positive number>' (to 0 at the end), got {value!r}{hint}"
    )


def linear_start(key: str, value: str) -> float:
    """The start of the linear schedule ``value`` (``lin_<positive number>``) of the
    hyperparameter ``key``; a clear error for anything else."""
    match = _LINEAR_FORM.fullmatch(value)
    start = float(match.group(1)) if match else None
    if start is None or not 0 < start < float("inf"):
        hint = ""
        try:
            float(value)
            hint = f" (YAML reads {value} as text: write it with a decimal point, e.g. 1.0e-4)"
        except ValueError:
            pass
        raise _scheduled_error(key, value, hint)
    return start


def check_scheduled(key: str, value: Any) -> None:
    """Refuse a value of a scheduled hyperparameter that SB3 would refuse only once the
    run has started: neither a linear schedule nor a number in range."""
    if isinstance(value, str):
        linear_start(key, value)
        return
    if value is None and key == "clip_range_vf":
        return
    number = isinstance(value, int | float) and not isinstance(value, bool)
    low_ok = number and (value >= 0 if key == "learning_rate" else value > 0)
    if not (low_ok and value < float("inf")):
        raise _scheduled_error(key, value)


#: environment keyword arguments a config may set, with their types
ENV_KEYS: dict[str, type | tuple[type, ...]] = {
    "session_s": (int, float),
    "decision_s": (int, float),
    "prescribed_radius": (int, float),
    "omega": (int, float),
    "max_center_speed": (int, float),
    "max_radius_rate": (int, float),
}


@dataclass
class TrainConfig:
    """One training run (see ``configs/ppo.yaml`` for a documented example)."""

    name: str
    algo: str
    total_timesteps: int
    env_id: str = "RehabCircle-v0"
    n_envs: int = 2
    #: how the ``n_envs`` training environments run: ``batched`` (one process, the
    #: intervals on threads: :class:`rehab_gym.agents.vec_env.BatchedVecEnv`),
    #: ``subproc`` (SB3's ``SubprocVecEnv``) or ``dummy`` (one after the other); the
    #: evaluation's sessions run batched with ``batched``, one after the other otherwise
    #: (the same sessions and returns either way)
    vec_env: str = "batched"
    seed: int = 0
    train_patients: str = "train"
    eval_patients: str = "validation"
    eval_freq: int = 10_000
    #: every evaluation runs this many sessions of each ``eval_patients`` patient, the
    #: same sessions (seeds) every time, so evaluations differ only by the policy
    eval_sessions_per_patient: int = 1
    #: also evaluate the policy before training (a candidate for the best model): for a
    #: residual policy, whose untrained actions are already its reference circle
    eval_at_start: bool = False
    checkpoint_freq: int = 20_000
    normalize: bool = True
    #: the policy sees the last ``frame_stack`` observations side by side (SB3's
    #: ``VecFrameStack`` over the normalised ones): an explicit short history
    frame_stack: int = 1
    #: append the session's visit summary to each observation
    #: (:mod:`rehab_gym.wrappers.visit_summary`): ``false``, ``true`` (the default grid of
    #: 3 x 3 x 3 cells), the grid as ``[cells_x, cells_y, cells_z]``, or a mapping
    #: ``{cells: [...], min_visits: n}`` (decisions a cell needs to be the best one)
    visit_summary: bool | list[int] | dict[str, Any] = False
    #: the policy's action is an offset from this circle's centre
    #: (:mod:`rehab_gym.wrappers.residual_action`): ``population`` (the ``train``
    #: population's least-effort centre, ``rehab_gym/data/population.json``), a centre
    #: ``[x, y, z]`` in m, ``probe`` (the probe policy plays each session's opening and
    #: the offset is from the centre it then holds: :mod:`rehab_gym.agents.probe_residual`)
    #: or ``null`` (no residual: the action is the centre itself)
    residual_center: str | list[float] | None = None
    #: how far an action of 1 moves from ``residual_center``, in normalised action units
    residual_scale: float = DEFAULT_SCALE
    #: what the agent learns from: ``observed`` (the environment's reward, what a real
    #: system measures) or ``ground_truth`` (each patient's effort gap, known only in
    #: simulation: :mod:`rehab_gym.agents.ground_truth_reward`; the map's effort at the
    #: commanded centre in training, the interval's ground-truth effort in the
    #: validation sessions that choose the model). The observation is the same either way.
    reward: str = "observed"
    env: dict[str, Any] = field(default_factory=dict)
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.env_id not in ENV_CLASSES:
            raise ValueError(
                f"config key 'env_id': {self.env_id!r} is not one of {', '.join(ENV_CLASSES)}"
            )
        if self.vec_env not in VEC_ENVS:
            raise ValueError(
                f"config key 'vec_env': {self.vec_env!r} is not one of {', '.join(VEC_ENVS)}"
            )
        if self.reward not in REWARDS:
            raise ValueError(
                f"config key 'reward': {self.reward!r} is not one of {', '.join(REWARDS)}"
            )
        if self.reward == "ground_truth" and self.env_id != "RehabCircle-v1":
            raise ValueError(
                "config key 'reward': 'ground_truth' needs env_id RehabCircle-v1 (its effort "
                f"maps are of the prescribed circle), got {self.env_id!r}"
            )
        if self.algo not in ALGORITHMS:
            raise ValueError(
                f"config key 'algo': {self.algo!r} is not one of {', '.join(ALGORITHMS)}"
            )
        for key in (
            "total_timesteps", "n_envs", "eval_freq", "eval_sessions_per_patient",
            "checkpoint_freq", "frame_stack",
        ):  # fmt: skip
            value = getattr(self, key)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"config key {key!r} must be a positive integer, got {value!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"config key 'seed' must be a non-negative integer, got {self.seed!r}")
        if not isinstance(self.eval_at_start, bool):
            raise ValueError(
                f"config key 'eval_at_start' must be true or false, got {self.eval_at_start!r}"
            )
        for key in ("train_patients", "eval_patients"):
            if getattr(self, key) not in PATIENT_SETS:
                raise ValueError(
                    f"config key {key!r}: no patient set {getattr(self, key)!r}; "
                    f"choose from {', '.join(PATIENT_SETS)}"
                )
        if self.train_patients == "test" or self.eval_patients == "test":
            raise ValueError("the test set is held out: train and evaluate on train / validation")
        if not isinstance(self.visit_summary, bool):
            spec = self.visit_summary
            if isinstance(spec, dict):
                unknown = set(spec) - {"cells", "min_visits"}
                if unknown:
                    raise ValueError(
                        f"config key 'visit_summary.{sorted(unknown)[0]}' is unknown; "
                        "allowed: cells, min_visits"
                    )
                spec = spec.get("cells", CELLS)
                m = self.visit_summary.get("min_visits", MIN_VISITS)
                if not isinstance(m, int) or isinstance(m, bool) or m < 1:
                    raise ValueError(
                        "config key 'visit_summary.min_visits' must be a positive integer, "
                        f"got {m!r}"
                    )
            try:
                check_cells(spec)
            except ValueError:
                raise ValueError(
                    f"config key 'visit_summary' must be true, false, three positive "
                    f"integers [cells_x, cells_y, cells_z] or a mapping of cells and "
                    f"min_visits, got {self.visit_summary!r}"
                ) from None
        rc = self.residual_center
        if rc is not None and rc not in ("population", "probe"):
            ok = isinstance(rc, list) and len(rc) == 3
            ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in rc)
            if not ok:
                raise ValueError(
                    "config key 'residual_center' must be 'population', 'probe', a centre "
                    f"[x, y, z] in m, or null, got {rc!r}"
                )
        if rc == "probe" and self.visit_summary is not False:
            raise ValueError(
                "config key 'residual_center': 'probe' does not combine with a visit_summary"
            )
        if rc == "probe" and self.env_id != "RehabCircle-v1":
            raise ValueError(
                "config key 'residual_center': 'probe' needs env_id RehabCircle-v1 (the probe "
                f"model's environment), got {self.env_id!r}"
            )
        rs = self.residual_scale
        if isinstance(rs, bool) or not isinstance(rs, int | float) or not 0 < rs < float("inf"):
            raise ValueError(f"config key 'residual_scale' must be a positive number, got {rs!r}")
        for key in SCHEDULED:
            if key in self.hyperparameters:
                check_scheduled(key, self.hyperparameters[key])
        if isinstance(self.hyperparameters.get("train_freq"), list):
            # YAML has no tuples; SB3 takes (n, "step" | "episode"), as RL Zoo converts it
            self.hyperparameters["train_freq"] = tuple(self.hyperparameters["train_freq"])
        for key, value in self.env.items():
            if key not in ENV_KEYS:
                raise ValueError(
                    f"config key 'env.{key}' is unknown; allowed: {', '.join(ENV_KEYS)}"
                )
            if not isinstance(value, ENV_KEYS[key]) or isinstance(value, bool) or value <= 0:
                raise ValueError(f"config key 'env.{key}' must be a positive number, got {value!r}")

    def algo_hyperparameters(self) -> dict[str, Any]:
        """The hyperparameters as the algorithm takes them: a ``lin_<value>`` schedule
        becomes SB3's ``LinearSchedule`` from ``value`` to 0 over the whole run. SB3
        counts progress against the run's total decisions, so its last update, which
        rounds the total up to whole rollouts, runs at 0; a resume to a larger total
        raises the rate to where the longer schedule stands, then falls to 0 at the new
        total."""
        from stable_baselines3.common.utils import LinearSchedule

        out = dict(self.hyperparameters)
        for key in SCHEDULED:
            if isinstance(out.get(key), str):
                out[key] = LinearSchedule(linear_start(key, out[key]), 0.0, 1.0)
        return out

    @property
    def visit_cells(self) -> tuple[int, int, int] | None:
        """The visit summary's grid, or ``None`` without a summary."""
        spec = self.visit_summary
        if spec is False:
            return None
        if isinstance(spec, dict):
            spec = spec.get("cells", CELLS)
        return CELLS if spec is True else check_cells(spec)

    @property
    def probe_lead_in(self) -> bool:
        """Whether the probe policy opens each session and the offsets are from its
        centre (``residual_center: probe``)."""
        return self.residual_center == "probe"

    def residual_center_m(self) -> list[float] | None:
        """The residual's fixed reference centre in m (``population`` read from its
        file), or ``None`` without one (no residual, or the probe's, which each session
        finds)."""
        if self.residual_center is None or self.probe_lead_in:
            return None
        if self.residual_center == "population":
            from rehab_gym.agents.policies import load_population

            return [float(v) for v in load_population()["center_m"]]
        return [float(v) for v in self.residual_center]

    @property
    def visit_min_visits(self) -> int:
        """Decisions a cell needs before it can be the summary's best one."""
        if isinstance(self.visit_summary, dict):
            return int(self.visit_summary.get("min_visits", MIN_VISITS))
        return MIN_VISITS

    @classmethod
    def load(cls, path: Path) -> TrainConfig:
        try:
            data = yaml.safe_load(Path(path).read_text("utf-8"))
        except FileNotFoundError:
            raise ValueError(f"no config file {path}") from None
        except IsADirectoryError:
            raise ValueError(f"config {path} is a folder, not a YAML file") from None
        except yaml.YAMLError as err:
            raise ValueError(
                f"config {path} is not valid YAML: {str(err).splitlines()[0]}"
            ) from None
        if not isinstance(data, dict):
            raise ValueError(f"config {path} must be a mapping of keys to values")
        known = {f.name for f in fields(cls)}
        for key in data:
            if key in RENAMED:
                raise ValueError(f"config key {key!r} was replaced: {RENAMED[key]}")
            if key not in known:
                raise ValueError(
                    f"config key {key!r} is unknown; allowed: {', '.join(sorted(known))}"
                )
        for key in ("name", "algo", "total_timesteps"):
            if key not in data:
                raise ValueError(f"config {path} needs the key {key!r}")
        for key in ("env", "hyperparameters", "policy_kwargs"):
            if key in data and not isinstance(data[key], dict):
                raise ValueError(f"config key {key!r} must be a mapping")
        return cls(**data)
