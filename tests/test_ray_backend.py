"""The Ray backend: a local Ray bound to 127.0.0.1, started and stopped by the call, and a
comparison whose every number equals the local backend's."""

from __future__ import annotations

import json
import math
import os
import shutil

import psutil
import pytest

from rehab_gym.cli import main

ray = pytest.importorskip("ray")


def test_ray_map_is_map_on_a_loopback_ray_it_starts_and_stops() -> None:
    from rehab_gym.distributed import ray_map

    assert not ray.is_initialized()
    seen: list[dict[str, object]] = []

    def look(result: float) -> None:  # runs in the driver while Ray is up
        [node] = ray.nodes()
        ours = {p.pid for p in psutil.Process().children(recursive=True)}
        listening = {
            c.laddr.ip.removeprefix("::ffff:")
            for c in psutil.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN and c.pid in ours
        }
        seen.append({
            "result": result,
            "node_ip": node["NodeManagerAddress"],
            "listening": listening,
            "cpus": ray.cluster_resources().get("CPU"),
            "usage_stats": os.environ.get("RAY_USAGE_STATS_ENABLED"),
        })  # fmt: skip

    out = ray_map(math.sqrt, [16.0, 2.25, 0.0], num_cpus=2, on_result=look)
    assert out == [4.0, 1.5, 0.0]  # in the items' order
    assert [s["result"] for s in seen] == out
    assert {s["node_ip"] for s in seen} == {"127.0.0.1"}
    # every Ray process this call started listens on the loopback address only
    assert set().union(*(s["listening"] for s in seen)) == {"127.0.0.1"}
    assert {s["cpus"] for s in seen} == {2.0}
    assert {s["usage_stats"] for s in seen} == {"0"}
    assert not ray.is_initialized()  # stopped again
    with pytest.raises(ValueError, match="invalid literal"):
        ray_map(int, ["12", "twelve"])  # a task's error, as its own type
    assert not ray.is_initialized()
    with pytest.raises(ValueError, match="num_cpus"):
        ray_map(int, ["1"], num_cpus=0)


def test_compare_on_ray_equals_the_local_backend(tmp_path, capsys) -> None:
    """Two patients x (fixed, oracle) as four Ray tasks: every episode number equal to the
    local run's, to the last digit."""
    cache = tmp_path / "oracles.json"  # a copy: a run never rewrites the committed table
    shutil.copy("models/oracles.json", cache)
    args = [
        "compare", "--patients", "test", "--n-patients", "2", "--policies", "fixed,oracle",
        "--session", "6", "--oracle-cache", str(cache), "--json",
    ]  # fmt: skip
    assert main([*args, "--jobs", "1"]) == 0
    local = json.loads(capsys.readouterr().out)
    assert main([*args, "--jobs", "2", "--backend", "ray"]) == 0
    remote = json.loads(capsys.readouterr().out)
    assert not ray.is_initialized()
    assert remote["provenance"]["backend"] == "ray"
    assert len(local["episodes"]) == 4
    assert remote["episodes"] == local["episodes"]
    assert remote["policies"] == local["policies"]


def test_an_address_without_the_ray_backend_is_a_one_line_error(capsys) -> None:
    code = main(["compare", "--n-patients", "1", "--address", "auto"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().splitlines() == [
        "rehab-gym compare: error: --address is only for --backend ray"
    ]


def test_the_ray_backend_without_ray_installed_is_a_one_line_error(capsys, monkeypatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a)
    )
    code = main(["compare", "--n-patients", "1", "--backend", "ray"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().splitlines() == [
        "rehab-gym compare: error: --backend ray needs Ray: pip install 'rehab_gym[ray]'"
    ]


def _tiny_config(tmp_path):  # type: ignore[no-untyped-def]
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(
        "name: tiny\nalgo: ppo\ntotal_timesteps: 128\nn_envs: 2\neval_freq: 128\n"
        "checkpoint_freq: 10000\nenv:\n  session_s: 2.0\n"
        "hyperparameters:\n  n_steps: 64\n  batch_size: 64\n  n_epochs: 1\n",
        "utf-8",
    )
    return cfg


def _weights(folder):  # type: ignore[no-untyped-def]
    import torch
    from stable_baselines3 import PPO

    model = PPO.load(str(folder / "model.zip"), device="cpu")
    return torch.cat([p.flatten() for p in model.policy.parameters()]).detach()


def test_train_seeds_on_ray_equal_the_local_runs(tmp_path, capsys) -> None:
    """Two seeds as Ray tasks and one after the other here: the same weights to the last
    bit, each seed's own (two seeds differ), each in its own folder."""
    import torch

    cfg = _tiny_config(tmp_path)
    for backend in ("local", "ray"):
        args = ["train", "--config", str(cfg), "--seeds", "3,4", "--out", str(tmp_path / backend)]
        assert main([*args, "--backend", backend, "--json"]) == 0
        result = json.loads(capsys.readouterr().out)
        assert result["backend"] == backend
        assert [r["seed"] for r in result["runs"]] == [3, 4]
        assert all(r["total_timesteps"] == 128 for r in result["runs"])
    assert not ray.is_initialized()
    for seed in (3, 4):
        local, remote = (_weights(tmp_path / b / f"seed_{seed}") for b in ("local", "ray"))
        assert torch.equal(local, remote)
    assert not torch.equal(_weights(tmp_path / "local/seed_3"), _weights(tmp_path / "local/seed_4"))


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (
            ["--backend", "ray"],
            "--backend ray runs the seeds of --seeds as Ray tasks; give --seeds",
        ),
        (["--seeds", "0,x"], "--seeds must be integers separated by commas, got '0,x'"),
        (["--seeds", "1,1"], "--seeds must be distinct, got '1,1'"),
        (["--seeds", "0,1", "--address", "auto"], "--address is only for --backend ray"),
    ],
)
def test_train_seed_options_are_one_line_errors(tmp_path, capsys, extra, message) -> None:
    code = main(["train", "--config", str(_tiny_config(tmp_path)), *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().splitlines() == [f"rehab-gym train: error: {message}"]
