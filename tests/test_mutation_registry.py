"""The policy registry and the ground-truth table, with the simulator's searches faked.

The effort maps and session oracles take minutes on the simulator; here
``rehab_gym.oracle``'s searches are replaced by fakes that record what they are asked
and answer from the patient's id, so the table's bookkeeping (what is computed, with
which settings, what is kept, what is written) is checked on its own.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import rehab_gym.oracle as oracle_module
from rehab_gym.agents import registry
from rehab_gym.agents.baseline import NestedPolynomialBaseline
from rehab_gym.agents.bo import BayesianOptimization
from rehab_gym.agents.dwell import DwellDesignFit
from rehab_gym.agents.esc import ExtremumSeeking
from rehab_gym.agents.policies import FixedCircle, OracleCircle, PopulationCircle
from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
from rehab_gym.physiology.patient import get_patient, patient_set

PATIENTS = patient_set("validation")[:3]

#: the v0 agent's environment (a model is played for an env: its decision length)
_V0_ENV = RehabCircleEnv(patients="default", session_s=1.0)


class _FakeMap:
    """What ``effort_maps`` returns for one patient: an oracle circle and a grid."""

    def __init__(self, patient_id: str, n: int) -> None:
        self.patient_id = patient_id
        self.oracle = SimpleNamespace(center=(0.001 * n, -0.002 * n, 0.003), effort_truth=0.01 * n)
        self.grid_axes = (np.array([-1.0, 1.0]), np.array([0.0, 2.0]), np.array([3.0]))
        self.grid_effort = np.full((2, 2, 1), float(n))


def _empty_zip(path: Path) -> None:
    """A zip archive with nothing in it: a model file the list's checks accept (what is
    inside is read only when the model is loaded)."""
    import zipfile

    zipfile.ZipFile(path, "w").close()


def _number(patient_id: str) -> int:
    return int(patient_id.rsplit("-", 1)[1]) + 1


@pytest.fixture
def fakes(monkeypatch):  # type: ignore[no-untyped-def]
    """Fake searches; the record of their calls."""
    calls: dict[str, list] = {"maps": [], "oracles": []}

    def effort_maps(patients, jobs=1, **kwargs):  # type: ignore[no-untyped-def]
        calls["maps"].append(([p.patient_id for p in patients], jobs, kwargs))
        return [_FakeMap(p.patient_id, _number(p.patient_id)) for p in patients]

    def session_oracles(patients, seeds, jobs=1, starts=None, **kwargs):  # type: ignore[no-untyped-def]
        calls["oracles"].append(
            ([p.patient_id for p in patients], list(seeds), jobs, starts, kwargs)
        )
        return [
            SimpleNamespace(
                center=(0.0, 0.01 * _number(p.patient_id), 0.0), effort_truth=0.1 + s,
                n_emg_mvc=0.2 + s, evaluations=7 + s, seed=s, grid_step=(0.01, 0.02, 0.03),
            )
            for p, s in zip(patients, seeds, strict=True)
        ]  # fmt: skip

    monkeypatch.setattr(oracle_module, "effort_maps", effort_maps)
    monkeypatch.setattr(oracle_module, "session_oracles", session_oracles)
    return calls


def test_effort_maps_are_computed_once_with_the_settings_asked_and_kept(tmp_path, fakes) -> None:
    cache = tmp_path / "deep" / "er" / "gt.json"  # its folders are made
    table = registry.effort_map_table(
        PATIENTS[:2], cache, grid=(3, 4, 5), refine=True, radius=0.04, omega=8.0, seed=3, jobs=2
    )
    assert fakes["maps"] == [(
        ["validation-000", "validation-001"], 2,
        {"radius": 0.04, "omega": 8.0, "grid": (3, 4, 5), "refine_levels": 2, "seed": 3},
    )]  # fmt: skip
    assert list(table) == ["validation-000", "validation-001"]
    second = table["validation-001"]
    assert second["patient"] == "validation-001"
    assert second["center_m"] == [0.002, -0.004, 0.003]
    assert second["effort_truth"] == 0.02
    assert second["grid_axes_m"] == [[-1.0, 1.0], [0.0, 2.0], [3.0]]
    assert second["grid_effort"] == [[[2.0], [2.0]], [[2.0], [2.0]]]
    assert second["kind"] == "effort_map"
    written = json.loads(cache.read_text("utf-8"))
    assert sorted(v["patient"] for v in written.values()) == ["validation-000", "validation-001"]

    # the same settings again, with one patient more: only that one is computed
    again = registry.effort_map_table(
        PATIENTS, cache, grid=(3, 4, 5), refine=True, radius=0.04, omega=8.0, seed=3, jobs=2
    )
    assert fakes["maps"][1][0] == ["validation-002"]
    assert again["validation-001"] == second and again["validation-002"]["effort_truth"] == 0.03
    # every setting is part of the key: a change computes the maps again
    for changed in ({"grid": (3, 4, 6)}, {"refine": False}, {"radius": 0.05}, {"omega": 9.0},
                    {"seed": 4}):  # fmt: skip
        settings = {"grid": (3, 4, 5), "refine": True, "radius": 0.04, "omega": 8.0, "seed": 3}
        registry.effort_map_table(PATIENTS[:1], cache, **{**settings, **changed})  # type: ignore[arg-type]
        assert fakes["maps"][-1][0] == ["validation-000"], changed
    assert fakes["maps"][-1][1] == 1  # jobs default to 1
    assert fakes["maps"][-4][2]["refine_levels"] == 0  # no refinement


def test_effort_maps_default_to_the_prescription_and_seed_0(tmp_path, fakes) -> None:
    registry.effort_map_table(PATIENTS[:1], tmp_path / "c.json", grid=(2, 2, 2), refine=False)
    assert fakes["maps"][0][1:] == (
        1,
        {"radius": 0.05, "omega": 10.0, "grid": (2, 2, 2), "refine_levels": 0, "seed": 0},
    )


def test_without_a_file_nothing_is_written_and_everything_is_computed(tmp_path, fakes) -> None:
    for _ in range(2):
        table = registry.effort_map_table(PATIENTS[:1], None, grid=(2, 2, 2), refine=False)
    assert len(fakes["maps"]) == 2 and table["validation-000"]["effort_truth"] == 0.01
    assert list(tmp_path.iterdir()) == []


def test_the_v0_oracle_is_the_refined_map_of_its_grid(tmp_path, fakes) -> None:
    table = registry.oracle_centers(PATIENTS[:2], tmp_path / "c.json", jobs=2)
    [(ids, jobs, kwargs)] = fakes["maps"]
    assert (ids, jobs) == (["validation-000", "validation-001"], 2)
    assert kwargs["grid"] == registry.V0_ORACLE_GRID == (3, 6, 3)
    assert kwargs["refine_levels"] == 2 and kwargs["radius"] == 0.05
    assert table["validation-000"]["center_m"] == [0.001, -0.002, 0.003]
    registry.oracle_centers(PATIENTS[:1], tmp_path / "d.json")
    assert fakes["maps"][-1][1] == 1


def test_the_session_oracle_starts_at_its_maps_centre_and_keeps_each_seed(tmp_path, fakes) -> None:
    from rehab_gym.oracle import SESSION_ORACLE_GRID

    cache = tmp_path / "gt.json"
    env = {"session_s": 30.0}
    table = registry.session_oracle_table(PATIENTS[:2], [5, 6], cache, env_kwargs=env, jobs=2)
    [(ids, jobs, kwargs)] = fakes["maps"]
    assert kwargs["grid"] == SESSION_ORACLE_GRID and kwargs["refine_levels"] == 0 and jobs == 2
    [(ids, seeds, jobs, starts, kwargs)] = fakes["oracles"]
    assert (ids, seeds, jobs) == (["validation-000", "validation-001"], [5, 6], 2)
    assert starts == [[0.001, -0.002, 0.003], [0.002, -0.004, 0.003]]  # the maps' centres
    assert kwargs == {"env_kwargs": env}
    second = table["validation-001"]
    assert second["patient"] == "validation-001" and second["center_m"] == [0.0, 0.02, 0.0]
    assert (second["effort_truth"], second["n_emg_mvc"]) == (6.1, 6.2)
    assert (second["evaluations"], second["seed"]) == (13, 6)
    assert second["grid_step_m"] == [0.01, 0.02, 0.03] and second["env"] == env
    assert second["kind"] == "session_oracle"
    # the map's grid comes with it, from the map of the same patient
    assert second["grid_axes_m"] == [[-1.0, 1.0], [0.0, 2.0], [3.0]]
    assert second["grid_effort"] == [[[2.0], [2.0]], [[2.0], [2.0]]]
    assert table["validation-000"]["grid_effort"] == [[[1.0], [1.0]], [[1.0], [1.0]]]

    # kept: the same patients and seeds compute nothing; another seed or env does
    registry.session_oracle_table(PATIENTS[:2], [5, 6], cache, env_kwargs=env)
    assert len(fakes["oracles"]) == 1 and len(fakes["maps"]) == 1
    registry.session_oracle_table(PATIENTS[:2], [5, 7], cache, env_kwargs=env)
    assert fakes["oracles"][-1][:2] == (["validation-001"], [7])
    assert fakes["oracles"][-1][2] == 1  # jobs default to 1
    registry.session_oracle_table(PATIENTS[:1], [5], cache, env_kwargs={"session_s": 60.0})
    assert fakes["oracles"][-1][:2] == (["validation-000"], [5])
    registry.session_oracle_table(PATIENTS[:1], [5], cache)
    assert fakes["oracles"][-1][4] == {"env_kwargs": {}}
    on_disk = json.loads(cache.read_text("utf-8"))
    assert sum(v["kind"] == "session_oracle" for v in on_disk.values()) == 5


def test_the_table_is_written_with_every_entry_it_was_read_with(tmp_path) -> None:
    path = tmp_path / "gt.json"
    here = {k: registry.simulator_hash(s) for k, s in registry.SCOPES.items()}
    path.write_text(json.dumps({
        "a": {"kind": "effort_map", "simulator": here["effort_map"]},
        "b": {"kind": "session_oracle", "simulator": here["session_oracle"]},
        "c": {"kind": "effort_map", "simulator": "older"},
        "d": {"kind": "something", "simulator": here["effort_map"]},
        "e": {"simulator": here["effort_map"]},
    }))  # fmt: skip
    store = registry.GroundTruthCache(path)
    assert store.get("c") == {"kind": "effort_map", "simulator": "older"}  # read as it is
    assert store.get("missing") is None
    store.put("session_oracle", "f", {"x": 1})
    assert store.table["f"] == {
        "x": 1,
        "kind": "session_oracle",
        "simulator": here["session_oracle"],
    }
    store.save()
    # nothing read is lost: other versions' entries and unknown kinds stay as they were
    assert set(json.loads(path.read_text("utf-8"))) == {"a", "b", "c", "d", "e", "f"}
    assert json.loads(path.read_text("utf-8"))["c"] == {"kind": "effort_map", "simulator": "older"}
    assert path.read_text("utf-8").startswith('{\n "a": {\n  "kind"')  # indented, sorted


def test_an_unreadable_table_is_refused_with_what_to_do(tmp_path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError) as err:
        registry.GroundTruthCache(bad)
    assert str(err.value).startswith(f"oracle cache {bad} is unreadable (")
    assert str(err.value).endswith("): name another file, or delete it if it is a damaged cache")
    bad.write_text("[1, 2]")
    with pytest.raises(ValueError) as err:
        registry.GroundTruthCache(bad)
    assert str(err.value) == (
        f"oracle cache {bad} is not a JSON object: name another file, or delete it if it "
        "is a damaged cache"
    )
    bad.write_text('{"name": "x", "entries": [1]}')  # another JSON file: not a table
    with pytest.raises(ValueError, match=r"is not a table of ground truth \(its entry 'name'"):
        registry.GroundTruthCache(bad)
    with pytest.raises(ValueError, match=rf"^oracle cache {re.escape(str(tmp_path))} is a folder"):
        registry.GroundTruthCache(tmp_path)
    missing = registry.GroundTruthCache(tmp_path / "none.json")
    assert missing.table == {}
    registry.GroundTruthCache(None).save()  # no file: nothing to write, no error


def test_ground_truth_keys_name_the_kind_and_patient_and_digest_the_rest(monkeypatch) -> None:
    p = get_patient("validation-003")
    key = registry.ground_truth_key("effort_map", p, grid=[3, 3, 3])
    kind, patient, digest = key.split("-", 1)[0], "-".join(key.split("-")[1:3]), key.split("-")[3]
    assert (kind, patient) == ("effort_map", "validation-003")
    assert len(digest) == 20 and int(digest, 16) >= 0
    # the fingerprint, the kind's simulator scope and every setting decide it
    other = get_patient("validation-004")
    assert registry.ground_truth_key("effort_map", other, grid=[3, 3, 3]).split("-")[3] != digest
    assert registry.ground_truth_key("effort_map", p, grid=[3, 3, 4]) != key
    assert registry.ground_truth_key("session_oracle", p, grid=[3, 3, 3]).split("-")[-1] != digest
    seen = []
    monkeypatch.setattr(registry, "simulator_hash", lambda scope: seen.append(scope) or scope)
    registry.ground_truth_key("effort_map", p)
    registry.ground_truth_key("session_oracle", p)
    assert seen == ["physics", "session"]


def test_each_name_makes_its_policy_for_the_env() -> None:
    env = RehabCircleV1Env(patients="validation-000")
    for name, cls in [("fixed", FixedCircle), ("population", PopulationCircle),
                      ("baseline", NestedPolynomialBaseline), ("dwell", DwellDesignFit),
                      ("bo", BayesianOptimization), ("esc", ExtremumSeeking)]:  # fmt: skip
        policy = registry.make_policy(name, env)
        assert type(policy) is cls, name
        assert policy.action_map is env.action_map, name
    oracle = registry.make_policy("oracle", env, [0.01, 0.0, -0.01])
    assert type(oracle) is OracleCircle
    np.testing.assert_allclose(env.action_map.to_circle(oracle.predict(env.observation_space.sample())[0])[0],
                               [0.01, 0.0, -0.01], atol=1e-6)  # fmt: skip
    with pytest.raises(ValueError) as err:
        registry.make_policy("oracle", env)
    assert str(err.value) == "the oracle policy needs the patient's oracle centre"
    env.close()


def test_a_model_name_loads_the_model_with_its_statistics() -> None:
    run = Path(__file__).resolve().parents[1] / "models" / "ppo_rehab_circle" / "best"
    policy = registry.make_policy(f"ppo:{run / 'best_model.zip'}", _V0_ENV)
    assert policy.name == "PPO(best_model)" and policy.normalization is not None
    assert type(policy.model).__name__ == "PPO"


def test_policy_lists_are_checked_with_messages(tmp_path) -> None:
    model = tmp_path / "m.zip"
    _empty_zip(model)
    assert registry.parse_policies(f" fixed , ,oracle,ppo:{model}") == [
        "fixed",
        "oracle",
        f"ppo:{model}",
    ]
    assert registry.parse_policies(",".join(registry.BUILTIN)) == list(registry.BUILTIN)
    for algo in registry.ALGORITHMS:
        assert registry.parse_policies(f"{algo}:{model}") == [f"{algo}:{model}"]
    cases = [
        (" , ", "--policies needs at least one policy"),
        ("fixed,random", "unknown policy 'random'; use fixed, population, baseline, dwell, bo, "
         "esc, probe, oracle or ALGO:MODEL.zip with ALGO in ppo, sac, td3, a2c, recurrentppo, tqc"),
        ("ppo:", "unknown policy 'ppo:'; use"),
        (f"dqn:{model}", "unknown policy 'dqn:"),
        (f"ppo:{tmp_path / 'none.zip'}", f"policy 'ppo:{tmp_path / 'none.zip'}': no model file "
         f"{tmp_path / 'none.zip'}"),
        ("fixed,bo,fixed", "--policies names a policy twice: fixed,bo,fixed"),
    ]  # fmt: skip
    for text, message in cases:
        with pytest.raises(ValueError) as err:
            registry.parse_policies(text)
        assert str(err.value).startswith(message), text
    (tmp_path / "a").mkdir()
    twin = tmp_path / "a" / "m.zip"
    _empty_zip(twin)
    with pytest.raises(ValueError) as err:
        registry.parse_policies(f"ppo:{model},ppo:{twin}")
    assert str(err.value) == (
        f"policies 'ppo:{model}' and 'ppo:{twin}' would both be reported as PPO(m); compare "
        "them in separate runs, or keep each model in its own seed_<s> folder"
    )
    assert registry.parse_policies(f"ppo:{model},tqc:{twin}") == [f"ppo:{model}", f"tqc:{twin}"]


def test_a_model_path_may_hold_a_colon(tmp_path) -> None:
    """Only the first colon separates the algorithm from the path (a folder named
    ``run:2`` is a valid path here)."""
    folder = tmp_path / "run:2"
    folder.mkdir()
    best = Path(__file__).resolve().parents[1] / "models" / "ppo_rehab_circle" / "best"
    for name in ("best_model.zip", "best_model_vecnormalize.pkl"):
        (folder / name).write_bytes((best / name).read_bytes())
    spec = f"ppo:{folder / 'best_model.zip'}"
    assert registry.parse_policies(f"fixed,{spec}") == ["fixed", spec]
    policy = registry.make_policy(spec, _V0_ENV)
    assert policy.name == "PPO(best_model)" and policy.normalization is not None
    other = tmp_path / "best_model.zip"  # a second model that would print alike
    _empty_zip(other)
    with pytest.raises(ValueError, match=r"would both be reported as PPO\(best_model\)"):
        registry.parse_policies(f"{spec},ppo:{other}")


def test_every_name_of_a_list_is_checked_whatever_comes_before_it(tmp_path) -> None:
    model, twin = tmp_path / "m.zip", tmp_path / "a" / "m.zip"
    twin.parent.mkdir()
    _empty_zip(model)
    _empty_zip(twin)
    with pytest.raises(ValueError, match="unknown policy 'random'"):
        registry.parse_policies(f"ppo:{model},random")  # after a model
    with pytest.raises(ValueError, match="would both be reported as PPO"):
        registry.parse_policies(f"fixed,ppo:{model},ppo:{twin}")  # after a built-in


def test_a_run_on_a_changed_simulator_adds_to_the_table_and_removes_nothing(
    tmp_path, monkeypatch
) -> None:
    """A session oracle searched on an edited simulator used to prune every entry of
    the committed table that the edit had made stale (95 of its 96 session oracles)."""
    path = tmp_path / "gt.json"
    store = registry.GroundTruthCache(path)
    store.put("session_oracle", "before", {"x": 1})
    store.save()
    monkeypatch.setattr(registry, "simulator_hash", lambda scope="session": "edited")
    store = registry.GroundTruthCache(path)
    store.put("session_oracle", "after", {"x": 2})
    store.save()
    on_disk = json.loads(path.read_text("utf-8"))
    assert on_disk["before"]["x"] == 1 and on_disk["after"]["simulator"] == "edited"
    assert on_disk["before"]["simulator"] != "edited"


def test_the_table_is_written_with_sorted_keys(tmp_path) -> None:
    """Sorted keys keep the committed table's diffs small: an entry added last, whose
    name sorts first, is written first, and its fields in order too."""
    path = tmp_path / "gt.json"
    store = registry.GroundTruthCache(path)
    store.put("effort_map", "b", {"z": 1, "a": 2})
    store.put("effort_map", "a", {"y": 3})
    store.save()
    text = path.read_text("utf-8")
    assert text.index('"a": {') < text.index('"b": {')
    entry_b = text[text.index('"b": {') :]
    assert entry_b.index('"a": 2') < entry_b.index('"kind"') < entry_b.index('"z": 1')


def test_a_seed_for_each_patient_or_a_clear_error(tmp_path, fakes) -> None:
    with pytest.raises(ValueError, match="zip"):
        registry.session_oracle_table(PATIENTS[:2], [0], tmp_path / "gt.json")
    assert fakes["oracles"] == []  # nothing computed for a truncated list


def test_the_committed_table_holds_every_map_the_comparisons_need(monkeypatch) -> None:
    """The committed table answers v0's oracle for the test patients, and v1's oracles
    with their starting maps for the test and validation patients, without a search:
    keys and settings as the comparisons make them."""
    from rehab_gym.physiology.patient import resolve_patients

    def no_search(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("a committed map was computed again")

    monkeypatch.setattr(oracle_module, "effort_maps", no_search)
    monkeypatch.setattr(oracle_module, "session_oracles", no_search)
    cache = registry.DEFAULT_ORACLE_CACHE
    for group in ("test", "validation"):
        patients = resolve_patients(group)
        v1 = registry.session_oracle_table(
            patients, list(range(len(patients))), cache, env_kwargs={"session_s": 60.0}
        )
        assert set(v1) == {p.patient_id for p in patients}
    v0 = registry.oracle_centers(resolve_patients("test"), cache)
    assert len(v0) == 24
