"""Policies by name, and the ground truth they are scored against (cached on disk).

Names on the command line: ``fixed``, ``population``, ``baseline``, ``dwell``, ``bo``,
``esc``, ``probe``, ``oracle`` and trained agents as ``ALGO:PATH`` (``ppo:models/x.zip``).

Ground truth (the oracle's circles, the patients' effort maps) is computed on the
simulator and kept in a JSON table (:class:`GroundTruthCache`, by default the committed
``models/oracles.json``). Each entry's key digests what decides it: the patient's
fingerprint, the radius, the angular speed, the session settings, the seed and
:func:`rehab_gym.sources.simulator_hash` of the simulator's code. A changed simulator or
setting therefore never gets a stale entry; entries of other simulator versions are
kept when the table is written (a changed simulator adds to the table and removes
nothing). Effort maps depend on the physics only; the v1 oracle
on the task and the environment too (:data:`SCOPES`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from rehab_gym.io_utils import atomic_write_text, file_in_the_way
from rehab_gym.physiology.patient import Patient
from rehab_gym.sources import simulator_hash

#: the hand-written policies; trained agents are named ``ppo:PATH`` / ``sac:PATH``
BUILTIN = ("fixed", "population", "baseline", "dwell", "bo", "esc", "probe", "oracle")
ALGORITHMS = ("ppo", "sac", "td3", "a2c", "recurrentppo", "tqc")


def _committed_table() -> Path:
    """The committed table of ground truth: ``models/oracles.json`` of the source
    checkout this package runs from (an editable install, as ``make venv`` makes it),
    whatever the working folder; outside a checkout, ``models/oracles.json`` of the
    working folder."""
    checkout = Path(__file__).resolve().parents[1] / "models" / "oracles.json"
    return checkout if checkout.is_file() else Path("models") / "oracles.json"


#: the committed table of ground truth (:func:`_committed_table`)
DEFAULT_ORACLE_CACHE = _committed_table()
#: the v0 oracle's effort-map grid (x, y, z)
V0_ORACLE_GRID = (3, 6, 3)


def check_model_file(algo: str, path: Path, name: str) -> None:
    """Refuse, before any session runs, a trained policy ``name`` (``algo:path``) whose
    file is missing, is not an SB3 model (a zip) or was saved by another algorithm."""
    import zipfile

    from rehab_gym.agents.trained import check_algorithm_of

    if not path.exists():
        raise ValueError(f"policy {name!r}: no model file {path}")
    if not path.is_file() or not zipfile.is_zipfile(path):
        raise ValueError(f"policy {name!r}: {path} is not a saved SB3 model (a .zip file)")
    check_algorithm_of(algo, path)


def parse_policies(text: str) -> list[str]:
    """Validate a comma-separated policy list, e.g. ``fixed,bo,oracle,ppo:models/x.zip``."""
    names = [p.strip() for p in text.split(",") if p.strip()]
    if not names:
        raise ValueError("--policies needs at least one policy")
    for n in names:
        algo, _, path = n.partition(":")
        if n in BUILTIN:
            continue
        if algo in ALGORITHMS and path:
            check_model_file(algo, Path(path), n)
            continue
        raise ValueError(
            f"unknown policy {n!r}; use {', '.join(BUILTIN)} or ALGO:MODEL.zip "
            f"with ALGO in {', '.join(ALGORITHMS)}"
        )
    if len(set(names)) != len(names):
        raise ValueError(f"--policies names a policy twice: {text}")
    from rehab_gym.agents.trained import trained_name

    shown: dict[str, str] = {}
    for n in names:
        algo, _, path = n.partition(":")
        if n in BUILTIN:
            continue
        label = trained_name(algo, Path(path))
        if label in shown:
            raise ValueError(
                f"policies {shown[label]!r} and {n!r} would both be reported as {label}; "
                "compare them in separate runs, or keep each model in its own seed_<s> folder"
            )
        shown[label] = n
    return names


def load_trained(spec: str) -> Any:
    """A trained stable-baselines3 model (with its VecNormalize statistics, if saved)."""
    from rehab_gym.agents.trained import TrainedPolicy

    algo, _, path = spec.partition(":")
    return TrainedPolicy.load(algo, Path(path))


def make_policy(name: str, env: Any, oracle_center: Any = None) -> Any:
    """The policy ``name`` for ``env`` (or its action map); ``oracle`` needs the centre."""
    if name == "fixed":
        from rehab_gym.agents.policies import FixedCircle

        return FixedCircle(env)
    if name == "population":
        from rehab_gym.agents.policies import PopulationCircle

        return PopulationCircle(env)
    if name == "baseline":
        from rehab_gym.agents.baseline import NestedPolynomialBaseline

        return NestedPolynomialBaseline(env)
    if name == "dwell":
        from rehab_gym.agents.dwell import DwellDesignFit

        return DwellDesignFit(env)
    if name == "bo":
        from rehab_gym.agents.bo import BayesianOptimization

        return BayesianOptimization(env)
    if name == "esc":
        from rehab_gym.agents.esc import ExtremumSeeking

        return ExtremumSeeking(env)
    if name == "probe":
        from rehab_gym.agents.probe import ProbeAndVerify

        return ProbeAndVerify(env)
    if name == "oracle":
        from rehab_gym.agents.policies import OracleCircle

        if oracle_center is None:
            raise ValueError("the oracle policy needs the patient's oracle centre")
        return OracleCircle(env, oracle_center)
    return load_trained(name).for_env(env)


#: which sources decide each kind of result (see :func:`rehab_gym.sources.simulator_hash`)
SCOPES = {"effort_map": "physics", "session_oracle": "session"}


def ground_truth_key(kind: str, patient: Patient, **settings: Any) -> str:
    """The cache key of a ground-truth result (see the module docstring)."""
    spec = {
        "kind": kind, "patient": patient.fingerprint, "simulator": simulator_hash(SCOPES[kind]),
        **settings,
    }  # fmt: skip
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:20]
    return f"{kind}-{patient.patient_id}-{digest}"


class GroundTruthCache:
    """A JSON table of ground-truth results keyed by :func:`ground_truth_key`."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self.table: dict[str, Any] = {}
        if path is None:
            return
        if path.is_dir():
            raise ValueError(f"oracle cache {path} is a folder, not a JSON file")
        above = file_in_the_way(path)  # where new entries go: checked before they are computed
        if above is not None:
            raise ValueError(f"oracle cache {path}: {above} is a file, not a folder")
        if path.exists():
            try:
                self.table = json.loads(path.read_text("utf-8"))
            except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
                raise ValueError(
                    f"oracle cache {path} is unreadable ({err}): name another file, or "
                    "delete it if it is a damaged cache"
                ) from None
            if not isinstance(self.table, dict):
                raise ValueError(
                    f"oracle cache {path} is not a JSON object: name another file, or "
                    "delete it if it is a damaged cache"
                )
            odd = next((k for k, v in self.table.items() if not isinstance(v, dict)), None)
            if odd is not None:  # another JSON file, not a table of ground truth
                raise ValueError(
                    f"oracle cache {path} is not a table of ground truth (its entry {odd!r} "
                    "is not an object): name another file, or delete it if it is a damaged cache"
                )

    def get(self, key: str) -> Any:
        return self.table.get(key)

    def put(self, kind: str, key: str, value: dict[str, Any]) -> None:
        self.table[key] = {**value, "kind": kind, "simulator": simulator_hash(SCOPES[kind])}

    def save(self) -> None:
        """Write the table: every entry it was read with, and those added. Entries of
        other simulator versions stay (their keys are never asked for by this one), so
        a run on a changed simulator adds to a table and loses nothing of it; a table of
        one version alone is derived into an empty file."""
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.path, json.dumps(self.table, indent=1, sort_keys=True))


def _map_entry(m: Any) -> dict[str, Any]:
    assert m.grid_axes is not None and m.grid_effort is not None
    return {
        "patient": m.patient_id,
        "center_m": list(m.oracle.center),
        "effort_truth": m.oracle.effort_truth,
        "grid_axes_m": [a.tolist() for a in m.grid_axes],
        "grid_effort": m.grid_effort.tolist(),
    }


def effort_map_table(
    patients: list[Patient],
    cache: Path | None,
    *,
    grid: tuple[int, int, int],
    refine: bool,
    radius: float = 0.05,
    omega: float = 10.0,
    seed: int = 0,
    jobs: int = 1,
) -> dict[str, Any]:
    """Each patient's effort map (grid, efforts, least-effort centre), computing the
    missing ones (:func:`rehab_gym.oracle.effort_maps`)."""
    from rehab_gym.oracle import effort_maps

    store = GroundTruthCache(cache)
    settings = {
        "grid": list(grid),
        "refine": refine,
        "radius": radius,
        "omega": omega,
        "seed": seed,
    }
    keys = {p.patient_id: ground_truth_key("effort_map", p, **settings) for p in patients}
    missing = [p for p in patients if store.get(keys[p.patient_id]) is None]
    if missing:
        maps = effort_maps(
            missing, jobs=jobs, radius=radius, omega=omega, grid=grid,
            refine_levels=2 if refine else 0, seed=seed,
        )  # fmt: skip
        for m, p in zip(maps, missing, strict=True):
            store.put("effort_map", keys[p.patient_id], _map_entry(m))
        store.save()
    return {p.patient_id: store.get(keys[p.patient_id]) for p in patients}


def oracle_centers(patients: list[Patient], cache: Path | None, jobs: int = 1) -> dict[str, Any]:
    """``RehabCircle-v0``'s oracle: each patient's least-effort circle of the
    prescribed radius on its :data:`V0_ORACLE_GRID` effort map, refined by a compass
    search (steady circles, one noise seed)."""
    return effort_map_table(patients, cache, grid=V0_ORACLE_GRID, refine=True, jobs=jobs)


def session_oracle_table(
    patients: list[Patient],
    seeds: list[int],
    cache: Path | None,
    *,
    env_kwargs: dict[str, Any] | None = None,
    jobs: int = 1,
) -> dict[str, Any]:
    """``RehabCircle-v1``'s oracle for each patient and seed: the constant centre of
    least session effort (:func:`rehab_gym.oracle.session_oracle`), with the patient's
    :data:`~rehab_gym.oracle.SESSION_ORACLE_GRID` effort map it started from."""
    from rehab_gym.oracle import SESSION_ORACLE_GRID, session_oracles

    kwargs = dict(env_kwargs or {})
    maps = effort_map_table(patients, cache, grid=SESSION_ORACLE_GRID, refine=False, jobs=jobs)
    store = GroundTruthCache(cache)
    keys = {
        p.patient_id: ground_truth_key("session_oracle", p, seed=s, env=kwargs)
        for p, s in zip(patients, seeds, strict=True)
    }
    todo = [
        (p, s)
        for p, s in zip(patients, seeds, strict=True)
        if store.get(keys[p.patient_id]) is None
    ]
    if todo:
        found = session_oracles(
            [p for p, _ in todo], [s for _, s in todo], jobs=jobs, env_kwargs=kwargs,
            starts=[maps[p.patient_id]["center_m"] for p, _ in todo],
        )  # fmt: skip
        for o, (p, _) in zip(found, todo, strict=True):
            store.put(
                "session_oracle",
                keys[p.patient_id],
                {
                    "patient": p.patient_id, "center_m": list(o.center),
                    "effort_truth": o.effort_truth, "n_emg_mvc": o.n_emg_mvc,
                    "evaluations": o.evaluations, "seed": o.seed,
                    "grid_step_m": list(o.grid_step), "env": kwargs,
                },
            )  # fmt: skip
        store.save()
    out = {}
    for p in patients:
        entry = dict(store.get(keys[p.patient_id]))
        m = maps[p.patient_id]
        entry["grid_axes_m"], entry["grid_effort"] = m["grid_axes_m"], m["grid_effort"]
        out[p.patient_id] = entry
    return out
