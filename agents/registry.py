"""Policies by name, and the oracle centres they need (cached on disk)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rehab_gym.agents.baseline import NestedPolynomialBaseline
from rehab_gym.agents.policies import FixedCircle, OracleCircle
from rehab_gym.io_utils import atomic_write_text
from rehab_gym.oracle import effort_maps
from rehab_gym.physiology.patient import Patient
from rehab_gym.task.action_map import ActionMap

#: the hand-written policies; trained agents are named ``ppo:PATH`` / ``sac:PATH``
BUILTIN = ("fixed", "baseline", "oracle")
ALGORITHMS = ("ppo", "sac", "td3", "a2c")


def parse_policies(text: str) -> list[str]:
    """Validate a comma-separated policy list, e.g. ``fixed,baseline,oracle,ppo:models/x.zip``."""
    names = [p.strip() for p in text.split(",") if p.strip()]
    if not names:
        raise ValueError("--policies needs at least one policy")
    for n in names:
        algo, _, path = n.partition(":")
        if n in BUILTIN:
            continue
        if algo in ALGORITHMS and path:
            if not Path(path).exists():
                raise ValueError(f"policy {n!r}: no model file {path}")
            continue
        raise ValueError(
            f"unknown policy {n!r}; use {', '.join(BUILTIN)} or ALGO:MODEL.zip "
            f"with ALGO in {', '.join(ALGORITHMS)}"
        )
    return names


def load_trained(spec: str) -> Any:
    """A trained stable-baselines3 model (with its VecNormalize statistics, if saved)."""
    from rehab_gym.agents.trained import TrainedPolicy

    algo, _, path = spec.partition(":")
    return TrainedPolicy.load(algo, Path(path))


def make_policy(name: str, action_map: ActionMap, oracle_center: Any = None) -> Any:
    if name == "fixed":
        return FixedCircle(action_map)
    if name == "baseline":
        return NestedPolynomialBaseline(action_map)
    if name == "oracle":
        if oracle_center is None:
            raise ValueError("the oracle policy needs the patient's oracle centre")
        return OracleCircle(action_map, oracle_center)
    return load_trained(name)


#: bump when the simulator's physics or the oracle search changes: old entries are ignored
ORACLE_CACHE_VERSION = 3
#: the committed table of oracle circles (regenerate with `rehab-gym compare` after
#: deleting it); entries are keyed by patient fingerprint and cache version
DEFAULT_ORACLE_CACHE = Path("models") / "oracles.json"


def oracle_key(patient: Patient) -> str:
    return f"v{ORACLE_CACHE_VERSION}-{patient.fingerprint}"


def oracle_centers(patients: list[Patient], cache: Path | None, jobs: int = 1) -> dict[str, Any]:
    """Each patient's oracle (centre, effort) from ``cache``, computing the missing ones.

    Keys combine the patient's fingerprint with :data:`ORACLE_CACHE_VERSION`, so a changed
    patient or simulator is never served a stale entry.
    """
    table: dict[str, Any] = {}
    if cache is not None and cache.exists():
        try:
            table = json.loads(cache.read_text("utf-8"))
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"oracle cache {cache} is unreadable ({err}); delete it") from None
    missing = [p for p in patients if oracle_key(p) not in table]
    if missing:
        for m, p in zip(effort_maps(missing, jobs=jobs), missing, strict=True):
            assert m.grid_axes is not None and m.grid_effort is not None
            table[oracle_key(p)] = {
                "patient": p.patient_id,
                "center_m": list(m.oracle.center),
                "effort_truth": m.oracle.effort_truth,
                "grid_axes_m": [a.tolist() for a in m.grid_axes],
                "grid_effort": m.grid_effort.tolist(),
            }
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(cache, json.dumps(table, indent=1, sort_keys=True))
    return {p.patient_id: table[oracle_key(p)] for p in patients}
