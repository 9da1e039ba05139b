"""User errors a new user met, each refused in one line before any work or any write.

Each case was found by running the commands as a user would: a config the algorithm
refuses, an output path that cannot be written, a model named with another algorithm,
a negative seed, a JSON file that is not a ground-truth table, a size beyond memory.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from rehab_gym.cli import main
from tests.conftest import main_status, one_line_error

ROOT = Path(__file__).resolve().parents[1]
PPO_V1 = ROOT / "models" / "ppo_stack_rehab_circle_v1" / "seed_0" / "best" / "best_model.zip"
TQC_V1 = ROOT / "models" / "tqc_rehab_circle_v1" / "seed_0" / "best" / "best_model.zip"
TINY = {
    "name": "tiny", "algo": "ppo", "total_timesteps": 64, "n_envs": 1, "eval_freq": 10_000,
    "checkpoint_freq": 64, "env": {"session_s": 1.0},
    "hyperparameters": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
}  # fmt: skip


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(folder.rglob("*"))
    }


# -- train --------------------------------------------------------------------------
@pytest.mark.parametrize(
    "change, needles",
    [
        ({"hyperparameters": {"n_epochz": 10}},
         ("'hyperparameters.n_epochz' is not an argument of PPO", "n_epochs")),
        ({"hyperparameters": {"seed": 3}}, ("'hyperparameters.seed' is set by rehab-gym train",)),
        ({"policy_kwargs": {"net_arc": [8]}},
         ("'policy_kwargs.net_arc' is not an argument of ActorCriticPolicy", "net_arch")),
        ({"hyperparameters": {"n_steps": 32, "batch_size": 1}},
         ("config tiny: PPO refuses its hyperparameters or policy_kwargs",)),
        ({"seed": -1}, ("config key 'seed' must be a non-negative integer",)),
    ],
)  # fmt: skip
def test_a_config_the_algorithm_refuses_leaves_an_earlier_run_untouched(
    tmp_path, capsys, change, needles
) -> None:
    """The earlier run's checkpoints, config and record stay as they were: the config is
    checked against the algorithm before the folder is touched (it used to move the
    checkpoints away and overwrite the config, then fail inside SB3 with a traceback)."""
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "model_64_steps.zip").write_bytes(b"earlier")
    (run / "config.yaml").write_text("earlier config\n")
    (run / "run_config.json").write_text("{}\n")
    before = _snapshot(run)
    config = tmp_path / "bad.yaml"
    data = {**TINY, **change}
    if "hyperparameters" in change:
        data["hyperparameters"] = {**TINY["hyperparameters"], **change["hyperparameters"]}
    config.write_text(yaml.safe_dump(data))
    code = main(["train", "--config", str(config), "--out", str(run)])
    one_line_error(capsys, code, *needles)
    assert _snapshot(run) == before


def test_train_names_a_folder_given_as_its_config_or_a_file_as_its_out(tmp_path, capsys) -> None:
    one_line_error(capsys, main(["train", "--config", str(tmp_path)]), "is a folder, not a YAML")
    config = tmp_path / "ok.yaml"
    config.write_text(yaml.safe_dump(TINY))
    taken = tmp_path / "taken"
    taken.write_text("a file")
    code = main(["train", "--config", str(config), "--out", str(taken / "run")])
    one_line_error(capsys, code, f"{taken} is a file, not a folder")
    code = main(["train", "--config", str(config), "--seeds", "0,-1"])
    one_line_error(capsys, code, "--seeds must be non-negative")


# -- compare -------------------------------------------------------------------------
@pytest.fixture
def no_sessions(monkeypatch):  # type: ignore[no-untyped-def]
    """compare's sessions must not start: the refusal comes first."""
    import rehab_gym.agents.compare as compare_module

    def refuse(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("the sessions ran before the arguments were checked")

    monkeypatch.setattr(compare_module, "compare", refuse)


@pytest.mark.parametrize(
    "extra, needle",
    [
        (("--out", "{dir}"), "is a folder, not a file"),
        (("--out", "{file}/result.json"), "is a file, not a folder"),
        (("--plots", "{file}"), "is a file, not a folder"),
        (("--learning-curve", "{dir}"), "--learning-curve draws into --plots"),
        (("--policies", ""), "--policies is empty"),
        (("--n-patients", "30"), "--n-patients 30: 'test' names 24 patients"),
        (("--seed", "-1"), "argument --seed: must be a non-negative whole number"),
    ],
)  # fmt: skip
def test_compare_refuses_where_its_results_cannot_go_before_any_session(
    tmp_path, capsys, no_sessions, extra, needle
) -> None:
    file = tmp_path / "a_file"
    file.write_text("x")
    args = [a.format(dir=tmp_path, file=file) for a in extra]
    code = main_status(["compare", "--patients", "test", "--policies", "fixed,oracle", *args])
    one_line_error(capsys, code, needle)


@pytest.mark.parametrize(
    "name, needle",
    [
        (f"sac:{PPO_V1}", "is not a sac model (its policy is from stable_baselines3.common"),
        (f"ppo:{TQC_V1}", f"name it tqc:{TQC_V1}"),
        (f"ppo:{ROOT / 'README.md'}", "README.md is not a saved SB3 model (a .zip file)"),
        (f"ppo:{ROOT / 'models'}", "models is not a saved SB3 model"),
    ],
)  # fmt: skip
def test_a_model_named_with_another_algorithm_is_refused_by_name(
    capsys, no_sessions, name, needle
) -> None:
    code = main(["compare", "--env", "RehabCircle-v1", "--patients", "test", "--policies", name])
    one_line_error(capsys, code, needle)


def test_the_95_percent_interval_of_one_patient_says_why_it_is_missing() -> None:
    from rehab_gym.agents.compare import mean_ci95
    from rehab_gym.cli.compare import _interval

    _, ci = mean_ci95([0.4])
    assert _interval(list(ci), "+.3f") == "[no CI: under 2 patients]"
    assert _interval(list(mean_ci95([0.2, 0.4])[1]), "+.3f").startswith("[-")


# -- other subcommands ----------------------------------------------------------------
@pytest.mark.parametrize(
    "args, needle",
    [
        (("track", "--seed", "-1"), "argument --seed: must be a non-negative whole number"),
        (("assess", "--seed", "-2", "--out", "x.npz"), "argument --seed: must be a non-negative"),
        (("video", "--seed", "-1", "--out", "x.gif"), "--seed"),
        (("probe-fit", "--seeds", "0,-1"), "--seeds must be non-negative"),
        (("probe-fit", "--out", "{dir}"), "is a folder, not a file"),
        (("population", "--out", "{dir}"), "is a folder, not a file"),
        (("assess", "--out", "{file}/rec.npz"), "is a file, not a folder"),
        (("assess", "--out", "{dir}/rec.txt"), "use a .npz file name"),
        (("convert", "{xdf}", "--out", "{dir}/rec.txt"), "--out"),
        (("convert", "{xdf}", "--out", "{file}/rec.npz"), "is a file, not a folder"),
        (("characterize", "{file}", "--save-polynomial", "{dir}"), "is a folder, not a file"),
        (("characterize", "{file}", "--save-polynomial", "{dir}/p.txt"), "use a .json file"),
        (("characterize", "{file}", "--save-polynomial", "{file}"), "is the input file"),
        (("convert", "{xdf}", "--out", "{file}"), "use a .npz file name"),
        (("population", "--oracle-cache", "{file}/o.json"), "is a file, not a folder"),
        (("video", "--policy", "", "--out", "x.gif"), "--policy is empty"),
        (("workspace", "--joint-margin", "10"), "--joint-margin must be in [0, 0.875) rad"),
        (("workspace", "--joint-margin", "-0.1"), "--joint-margin must be in [0,"),
        (("workspace", "--min-relative-manipulability", "2"),
         "--min-relative-manipulability must be in [0, 1)"),
        (("workspace", "--resolution", "0.02", "--joint-margin", "0.87"),
         "no grid point is admissible"),
        (("soak", "--steps", "1e3"), "argument --steps: not a whole number"),
    ],
)  # fmt: skip
def test_user_errors_of_the_other_subcommands_are_one_line(tmp_path, capsys, args, needle) -> None:
    file = tmp_path / "a_file"
    file.write_text("x")
    xdf = tmp_path / "session.xdf"  # an XDF by its name: the --out check comes before its reading
    xdf.write_bytes(b"XDF:")
    argv = [a.format(dir=tmp_path, file=file, xdf=xdf) for a in args]
    line = one_line_error(capsys, main_status(argv), needle)
    if argv[0] == "convert" and argv[-1].endswith(".txt"):
        assert "use a .npz file name" in line


def test_a_size_beyond_memory_is_one_line_not_a_traceback(capsys, monkeypatch) -> None:
    import rehab_gym.cli.track as track

    def too_big(args):  # type: ignore[no-untyped-def]
        raise MemoryError("Unable to allocate 7.28 TiB for an array with shape (1000000000000,)")

    monkeypatch.setattr(track, "run", too_big)
    one_line_error(capsys, main(["track"]), "not enough memory for what was asked", "7.28 TiB")


def test_the_committed_table_is_found_from_any_working_folder(tmp_path, monkeypatch) -> None:
    """Run from another folder, compare reads the checkout's committed table (no oracle
    is searched) instead of computing the oracles again into a stray
    ``./models/oracles.json``."""
    import rehab_gym.oracle as oracle_module
    from rehab_gym.agents import registry

    def no_search(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("an oracle was searched: the committed table was not read")

    monkeypatch.setattr(oracle_module, "effort_maps", no_search)
    monkeypatch.setattr(oracle_module, "session_oracles", no_search)
    monkeypatch.chdir(tmp_path)
    assert registry._committed_table() == ROOT / "models" / "oracles.json"
    argv = ["compare", "--env", "RehabCircle-v1", "--patients", "test-000",
            "--policies", "fixed,oracle", "--jobs", "1", "--json"]  # fmt: skip
    assert main(argv) == 0
    assert list(tmp_path.iterdir()) == []  # no ./models/oracles.json, nothing else


def test_every_committed_config_is_accepted_by_its_algorithm() -> None:
    """The check before a run refuses nothing the project's own configs hold."""
    from rehab_gym.agents.config import TrainConfig
    from rehab_gym.agents.train import check_algorithm_arguments

    configs = sorted((ROOT / "configs").glob("*.yaml"))
    assert len(configs) >= 10
    for path in configs:
        cfg = TrainConfig.load(path)
        recorded = (dict(cfg.hyperparameters), dict(cfg.policy_kwargs))
        check_algorithm_arguments(cfg)
        # the config as the YAML has it: SB3 writes into the dicts it is given
        assert (cfg.hyperparameters, cfg.policy_kwargs) == recorded, path.name


def test_the_check_builds_the_configs_own_number_of_sessions() -> None:
    """SB3 needs n_steps x n_envs > 1: with 2 sessions of 1 step that holds, and the
    check says so as the real run would, not as one session would."""
    from rehab_gym.agents.config import TrainConfig
    from rehab_gym.agents.train import check_algorithm_arguments

    data = {**TINY, "n_envs": 2, "hyperparameters": {"n_steps": 1, "batch_size": 2}}
    check_algorithm_arguments(TrainConfig(**data))
    with pytest.raises(ValueError, match="n_envs=1"):
        check_algorithm_arguments(TrainConfig(**{**data, "n_envs": 1}))
