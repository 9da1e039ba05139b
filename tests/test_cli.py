"""The rehab-gym command line: --help, --json, plots and user errors."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rehab_gym.cli import SUBCOMMANDS, main


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "rehab_gym.cli", *args], capture_output=True, text=True, check=False
    )


@pytest.mark.parametrize("name", [m.NAME for m in SUBCOMMANDS])
def test_every_subcommand_has_help(name, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    assert "--json" in capsys.readouterr().out


def test_track_json_is_one_object_with_units(tmp_path) -> None:
    plot = tmp_path / "t.png"
    proc = run_cli("track", "--duration", "2", "--json", "--plot", str(plot))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["trajectory"] == "circle"
    assert set(out["rmse_mm"]) == {"x", "y", "z", "total"}
    assert out["rmse_mm"]["total"] < 1.0
    assert {"peak_force_n", "rms_force_n", "saturation_fraction", "duration_s"} <= set(out)
    assert plot.stat().st_size > 10_000


def test_workspace_json(tmp_path) -> None:
    proc = run_cli("workspace", "--resolution", "0.01", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert 0.95 < out["box_admissible_fraction"] < 1.0  # the URDF shoulder stop: see README
    assert out["table4_box_m"]["z"] == [-0.07, 0.065]


@pytest.mark.parametrize(
    "args, needle",
    [
        (("track", "--duration", "-3"), "must be a positive number"),
        (("track", "--trajectory", "square"), "invalid choice"),
        (("track", "--duration", "1", "--plot", "out.txt"), "use a .png"),
        (("workspace", "--min-relative-manipulability", "2"), "--min-relative-manipulability"),
    ],
)
def test_user_errors_exit_2_with_one_line(args, needle) -> None:
    proc = run_cli(*args)
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def _figures(node: object, path: str = "") -> list[tuple[str, object]]:
    """Every leaf of a JSON tree as (path, value); a dict with an ``error`` is refused."""
    if isinstance(node, dict):
        assert "error" not in node, f"{path}: {node['error']}"
        return [leaf for k, v in node.items() for leaf in _figures(v, f"{path}.{k}")]
    if isinstance(node, list):
        return [leaf for i, v in enumerate(node) for leaf in _figures(v, f"{path}[{i}]")]
    return [(path, node)]


def test_bench_quick_smoke(capsys) -> None:
    """``bench --quick`` runs and reports every figure (timings are never asserted)."""
    assert main(["bench", "--quick", "--profile", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    parts = {p["part"].strip(): p for p in out["profile"]["parts"]}
    # every profiled part was found, and the parts of the session lie within env.step
    assert all(p["s"] > 0 for p in parts.values()), parts
    assert parts["env.step, all"]["share"] == 1.0
    assert parts["session: CoupledSession.run_interval"]["s"] <= parts["env.step, all"]["s"]
    # every measurement ran (none reports an error) and gave its figures
    figures = dict(_figures(out))
    for key, figure in (
        ("physics_limit", "sim_s_per_wall_s"),
        ("environment", "env_steps_per_s"),
        ("overhead_ratio", "median"),
        ("vectorised", "steps_per_s"),
        ("reference_reacher_v5", "steps_per_s"),
        ("characterisation", "ms"),
        ("emg_filter", "streaming_samples_per_s"),
        ("emg_filter", "direct_samples_per_s"),
        ("batched", "batched_speedup_2"),
        ("batched", "per_env_cost_ratio_8"),
        ("batched", "physics_two_threads_speedup"),
        ("batched", "one_env_steps_per_s"),
    ):
        assert figure in out[key], (key, out[key])
    # the overhead's split: the compiled intervals run within env.step, so in every
    # repetition (and hence in each order statistic) they lie below the whole ratio
    for stat in ("min", "median", "max"):
        assert 0 < out["overhead_compiled_ratio"][stat] < out["overhead_ratio"][stat], stat
    assert out["compiled_interval_wall_s"]["max"] < out["environment"]["wall_s"]["max"]
    batched = out["batched"]
    assert sorted(batched["batched_steps_per_s"], key=int) == ["1", "2", "4", "8"]
    cores = batched["cores"]
    assert batched["threads"] == {str(n): min(n, cores) for n in (1, 2, 4, 8)}
    assert out["peak_memory_one_env_mb"] > 0
    if cores >= 2 and hasattr(os, "sched_setaffinity"):  # a speed over the fastest's
        assert batched["slowest_core_speed"]["max"] <= 1.0
    else:
        assert batched["slowest_core_speed"] is None
        figures.pop(".batched.slowest_core_speed")
    # every number is finite and positive, and each spread is ordered
    numbers = {p: v for p, v in figures.items() if not isinstance(v, bool | str)}
    bad = {p: v for p, v in numbers.items() if not (isinstance(v, int | float) and v > 0)}
    assert not bad and all(math.isfinite(v) for v in numbers.values()), bad
    spreads = [p[: -len(".median")] for p in numbers if p.endswith(".median")]
    assert len(spreads) >= 11
    for p in spreads:
        assert numbers[f"{p}.min"] <= numbers[f"{p}.median"] <= numbers[f"{p}.max"], p
    assert out["physics_limit"]["physics_steps"] == 5000 and out["environment"]["env_steps"] == 50


@pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="needs a thread's cores to be choosable, and two of them",
)
def test_the_bench_times_each_core_on_that_core_alone() -> None:
    """``_core_speeds`` runs its function once per core available, the thread on that
    core alone each time, in order, and gives the thread its cores back after."""
    from rehab_gym.bench import MAX_CORES_TIMED, _core_speeds

    before = os.sched_getaffinity(0)
    seen: list[set[int]] = []
    speeds = _core_speeds(lambda: seen.append(os.sched_getaffinity(0)))
    assert seen == [{c} for c in sorted(before)[:MAX_CORES_TIMED]]
    assert speeds is not None and len(speeds) == len(seen) and min(speeds) > 0
    assert os.sched_getaffinity(0) == before


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video_writes_one_frame_per_decision(tmp_path, capsys, suffix) -> None:
    import imageio.v3 as iio

    out = tmp_path / f"fixed{suffix}"
    args = ["video", "--policy", "fixed", "--session", "1", "--out", str(out), "--json"]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 10
    frames = iio.imread(out, index=None) if suffix == ".gif" else list(iio.imiter(out))
    assert len(frames) == 10 and frames[0].shape[-1] == 3
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary file left


def test_video_refuses_a_zero_frame_rate(tmp_path) -> None:
    proc = run_cli("video", "--fps", "0", "--out", str(tmp_path / "v.gif"))
    assert proc.returncode == 2 and "positive whole number" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_video_refuses_a_gif_beyond_memory_before_any_frame(tmp_path, capsys, monkeypatch) -> None:
    """A GIF is encoded from every frame at once: one that would not fit is refused
    before the session plays (it ran to the end, then failed), with the .mp4 remedy."""
    from rehab_gym.cli import video

    monkeypatch.setattr(video, "_free_memory_bytes", lambda: 2**27)  # 128 MiB free
    steps = []
    monkeypatch.setattr(video._FrameSink, "add", lambda self, frame: steps.append(1))
    out = tmp_path / "long.gif"
    out.write_bytes(b"earlier")
    assert main(["video", "--policy", "fixed", "--session", "60", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "holds 600 frames and needs about 2.1 GiB of memory to encode" in err, err
    assert "record an .mp4" in err
    assert steps == [] and out.read_bytes() == b"earlier"


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video_cut_short_leaves_no_file_and_an_earlier_one_as_it_was(
    tmp_path, capsys, monkeypatch, suffix
) -> None:
    from rehab_gym.cli import video

    real_add = video._FrameSink.add

    def add(self, frame):  # type: ignore[no-untyped-def]
        if self.count == 4:
            raise ValueError("cut short")
        real_add(self, frame)

    monkeypatch.setattr(video._FrameSink, "add", add)
    out = tmp_path / f"v{suffix}"
    out.write_bytes(b"earlier")
    assert main(["video", "--policy", "fixed", "--session", "1", "--out", str(out)]) == 2
    assert "cut short" in capsys.readouterr().err
    assert out.read_bytes() == b"earlier"
    assert [q.name for q in tmp_path.iterdir()] == [out.name]  # no temporary file left


def test_an_mp4s_frames_go_to_the_encoder_as_they_come(tmp_path, monkeypatch) -> None:
    """An .mp4 keeps no frames: each goes to the encoder when it is drawn (one
    ``append_data`` per frame, none held), so a long session's video needs no more
    memory than a short one's."""
    import imageio.v2 as imageio

    from rehab_gym.cli import video

    sent, held = [], []
    real_writer, real_add = imageio.get_writer, video._FrameSink.add

    def get_writer(*args, **kwargs):  # type: ignore[no-untyped-def]
        writer = real_writer(*args, **kwargs)
        append = writer.append_data
        writer.append_data = lambda frame: (sent.append(1), append(frame))
        return writer

    def add(self, frame):  # type: ignore[no-untyped-def]
        real_add(self, frame)
        held.append((len(sent), self._frames))

    monkeypatch.setattr(imageio, "get_writer", get_writer)
    monkeypatch.setattr(video._FrameSink, "add", add)
    out = tmp_path / "v.mp4"
    assert main(["video", "--policy", "fixed", "--session", "1", "--out", str(out)]) == 0
    assert held == [(k, None) for k in range(1, 11)]


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_a_video_written_over_an_earlier_one_keeps_its_permissions(tmp_path, suffix) -> None:
    import imageio.v3 as iio

    out = tmp_path / f"v{suffix}"
    out.write_bytes(b"earlier")
    out.chmod(0o640)
    assert main(["video", "--policy", "fixed", "--session", "0.5", "--out", str(out)]) == 0
    assert out.stat().st_mode & 0o777 == 0o640
    frames = iio.imread(out, index=None) if suffix == ".gif" else list(iio.imiter(out))
    assert len(frames) == 5
    assert [q.name for q in tmp_path.iterdir()] == [out.name]


#: committed models of each environment version (v0: 24 observations and 4 actions; v1:
#: a frame stack of 8 observations of 23 entries, and 3 actions)
MODELS = Path(__file__).resolve().parents[1] / "models"
V0_MODEL = f"ppo:{MODELS / 'ppo_rehab_circle' / 'best' / 'best_model.zip'}"
V1_MODEL = f"ppo:{MODELS / 'ppo_stack_rehab_circle_v1' / 'seed_0' / 'best' / 'best_model.zip'}"


def test_video_records_a_v1_model_on_v1(tmp_path, capsys) -> None:
    import imageio.v3 as iio

    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    out = tmp_path / "v1.gif"
    args = ["video", "--env", "RehabCircle-v1", "--policy", V1_MODEL, "--session", "2"]
    assert main([*args, "--out", str(out), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    env = RehabCircleV1Env(patients="default", session_s=2.0)
    decisions = math.ceil(env.session_s / env.decision_s - 1e-9)
    env.close()
    assert decisions == 20
    assert shown["frames"] == decisions and shown["env"] == "RehabCircle-v1"
    assert shown["policy"] == "PPO(seed_0/best_model)"
    assert len(iio.imread(out, index=None)) == decisions


def test_video_v1_oracle_is_the_session_oracle_of_the_seed(tmp_path, capsys, monkeypatch) -> None:
    from rehab_gym.agents import registry

    asked = []

    def session_oracle_table(patients, seeds, cache, *, env_kwargs=None, jobs=1):
        asked.append(([p.patient_id for p in patients], seeds, env_kwargs, cache))
        return {p.patient_id: {"center_m": [0.0, 0.01, 0.0]} for p in patients}

    def oracle_centers(*_args, **_kwargs):
        raise AssertionError("v0's oracle asked for on v1")

    monkeypatch.setattr(registry, "session_oracle_table", session_oracle_table)
    monkeypatch.setattr(registry, "oracle_centers", oracle_centers)
    out = tmp_path / "oracle.gif"
    args = ["video", "--env", "RehabCircle-v1", "--policy", "oracle", "--seed", "3"]
    cache = tmp_path / "oracles.json"  # the table named, not the committed one
    argv = [*args, "--session", "0.5", "--out", str(out), "--oracle-cache", str(cache)]
    assert main([*argv, "--json"]) == 0
    assert asked == [(["default"], [3], {"session_s": 0.5}, cache)]
    assert json.loads(capsys.readouterr().out)["frames"] == 5


def test_video_refuses_a_v0_model_on_v1(tmp_path) -> None:
    out = tmp_path / "v.gif"
    proc = run_cli(
        "video", "--env", "RehabCircle-v1", "--policy", V0_MODEL, "--session", "1",
        "--out", str(out),
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("rehab-gym video: error:") and "RehabCircle-v1" in lines[0]
    assert not out.exists()


def test_video_refuses_a_v1_model_on_v0(tmp_path, capsys) -> None:
    out = tmp_path / "v.gif"
    args = ["video", "--policy", V1_MODEL, "--session", "1", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "RehabCircle-v0" in err[0], err
    assert not out.exists()


def test_video_help_shows_the_defaults(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["video", "--help"])
    shown = " ".join(capsys.readouterr().out.split())
    for default in ("RehabCircle-v0", "baseline", "default", "30.0", "0", "10"):
        assert f"(default: {default})" in shown, default
    assert "{RehabCircle-v0,RehabCircle-v1}" in shown
