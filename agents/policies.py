"""Fixed-circle policies: the prescription at the origin, the population's best centre
and the oracle's circle.

All implement stable-baselines3's ``predict`` protocol, accept a single observation or a
batch (one row per environment of a vector env), and are built from an environment
(bare, wrapped or vectorised; ``RehabCircle-v0`` or ``-v1``) or its action map.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import rehab_gym
from rehab_gym.agents.episodes import as_action_map
from rehab_gym.wrappers.residual_action import DEFAULT_SCALE, ResidualAction

#: the committed population centre (``rehab-gym population`` regenerates it)
POPULATION_FILE = Path(rehab_gym.__file__).resolve().parent / "data" / "population.json"


class ConstantCircle:
    """Always asks for the same circle (centre ``(x, y, z)`` m, radius m)."""

    name = "ConstantCircle"

    def __init__(self, env_or_map: Any, center: Any, radius: float | None = None) -> None:
        self.action_map = as_action_map(env_or_map)
        self.center = tuple(float(v) for v in center)
        if len(self.center) != 3:
            raise ValueError(f"a centre has three components (x, y, z), got {center!r}")
        self.radius = float(self.action_map.prescribed_radius if radius is None else radius)
        self._action = self.action_map.circle_to_action(self.center, self.radius)

    def predict(
        self,
        observation: NDArray[np.floating],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        obs = np.asarray(observation)
        if obs.ndim == 1:
            return self._action.copy(), state
        return np.tile(self._action, (obs.shape[0], 1)), state


class FixedCircle(ConstantCircle):
    """The prescription without adaptation: the prescribed circle at the origin."""

    name = "FixedCircle"

    def __init__(self, env_or_map: Any) -> None:
        super().__init__(env_or_map, (0.0, 0.0, 0.0))


class PopulationCircle(ConstantCircle):
    """The prescribed circle at the centre of least mean ground-truth effort over the
    ``train`` patients' effort maps: the best single centre for the population, the bar
    for "adapts to this patient" (a policy that only learns a population-wide shift
    reaches it without adapting to anyone).

    The centre is read from :data:`POPULATION_FILE` (computed from the ``train`` set only,
    never from validation or test patients; ``rehab-gym population`` regenerates it).
    """

    name = "PopulationCircle"

    def __init__(self, env_or_map: Any, center: Any = None, path: Path | None = None) -> None:
        if center is None:
            center = load_population(path)["center_m"]
        super().__init__(env_or_map, center)


class OracleCircle(ConstantCircle):
    """The least-effort circle of the prescribed radius (privileged: a bound, not a rival).

    Its centre comes from :func:`rehab_gym.oracle.session_oracle`, searched on the
    simulator's ground-truth effort of whole sessions.
    """

    name = "OracleCircle"

    def __init__(self, env_or_map: Any, oracle_center: Any) -> None:
        super().__init__(env_or_map, oracle_center)


def load_population(path: Path | None = None) -> dict[str, Any]:
    """The committed population centre and how it was made."""
    path = path or POPULATION_FILE
    try:
        data = json.loads(Path(path).read_text("utf-8"))
    except FileNotFoundError:
        raise ValueError(
            f"no population centre at {path}: run `rehab-gym population` to compute it"
        ) from None
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"population file {path} is unreadable ({err})") from None
    if "center_m" not in data or len(data["center_m"]) != 3:
        raise ValueError(f"population file {path} has no centre_m of three numbers")
    return data  # type: ignore[no-any-return]


def population_residual(env: Any, scale: float = DEFAULT_SCALE) -> ResidualAction:
    """``env`` with its action an offset from the committed population centre
    (:class:`~rehab_gym.wrappers.residual_action.ResidualAction` about
    :func:`load_population`'s centre): the residual of ``configs/ppo_residual_v1.yaml``
    as a Gymnasium wrapper, for RL Zoo's ``env_wrapper`` key
    (``configs/rl_zoo/ppo_residual.yml``)."""
    return ResidualAction(env, load_population()["center_m"], scale)
