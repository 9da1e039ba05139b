"""The Ray backend: a local Ray bound to 127.0.0.1, started and stopped by the call, and a
comparison whose every number equals the local backend's."""

from __future__ import annotations

import json
import math
import os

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
    args = [
        "compare", "--patients", "test", "--n-patients", "2", "--policies", "fixed,oracle",
        "--session", "6", "--oracle-cache", "models/oracles.json", "--json",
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
