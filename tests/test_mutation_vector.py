"""The vector env's attribute and call plumbing against what each environment holds
(written against the mutants mutation testing left alive in ``rehab_gym/envs/vector.py``,
see docs/mutation.md): Gymnasium's ``call``, ``get_attr``, ``set_attr`` and ``render``
must reach every environment, in order, and nothing else."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym.envs import vector
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
from rehab_gym.envs.vector import RehabCircleVectorEnv

pytestmark = pytest.mark.wall_limit(300)  # as tests/test_vector_env.py's

KW = {"patients": "default", "session_s": 1.0}


@pytest.fixture
def batch():  # type: ignore[no-untyped-def]
    vec = RehabCircleVectorEnv(3, env_class=RehabCircleV1Env, threads=1, **KW)
    yield vec
    vec.close()


def test_get_attr_reads_each_environment_in_order(batch) -> None:  # type: ignore[no-untyped-def]
    for i, env in enumerate(batch.envs):
        env.label = f"env {i}"
    assert batch.get_attr("label") == ("env 0", "env 1", "env 2")
    assert batch.get_attr("decision_s") == (0.1, 0.1, 0.1)
    with pytest.raises(AttributeError, match="no_such_attribute"):
        batch.get_attr("no_such_attribute")


def test_set_attr_sets_one_value_for_all_or_one_per_environment(batch) -> None:  # type: ignore[no-untyped-def]
    batch.set_attr("label", "same")
    assert [env.label for env in batch.envs] == ["same"] * 3
    batch.set_attr("label", ["a", "b", "c"])
    assert [env.label for env in batch.envs] == ["a", "b", "c"]
    batch.set_attr("label", ("x", "y", "z"))
    assert [env.label for env in batch.envs] == ["x", "y", "z"]
    with pytest.raises(ValueError) as info:
        batch.set_attr("label", ["a", "b"])
    assert str(info.value) == "set_attr needs 3 values, got 2"
    assert [env.label for env in batch.envs] == ["x", "y", "z"]  # nothing set


def test_call_calls_methods_with_their_arguments_and_reads_plain_attributes(batch) -> None:  # type: ignore[no-untyped-def]
    calls = []
    for i, env in enumerate(batch.envs):
        env.echo = lambda *a, i=i, **k: calls.append((i, a, k)) or (i, a, k)
        env.label = i * 10
    out = batch.call("echo", 1, 2, key="v")
    assert out == tuple((i, (1, 2), {"key": "v"}) for i in range(3))
    assert calls == list(out)  # each called once, in order
    assert batch.call("label") == (0, 10, 20)


def test_render_gives_one_frame_per_environment_or_none() -> None:
    vec = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, threads=1, **KW)
    try:
        vec.reset(seed=0)
        assert vec.render() is None
    finally:
        vec.close()
    vec = RehabCircleVectorEnv(
        2, env_class=RehabCircleV1Env, threads=1, render_mode="rgb_array", **KW
    )
    try:
        assert vec.render_mode == "rgb_array"
        vec.reset(seed=0)
        frames = vec.render()
        assert isinstance(frames, tuple) and len(frames) == 2
        for frame, env in zip(frames, vec.envs, strict=True):
            assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
            np.testing.assert_array_equal(frame, env.render())  # each its own scene's
    finally:
        vec.close()


def test_the_cores_fall_back_to_the_cpu_count_and_then_to_one(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(vector.os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    assert vector.available_cores() == 3
    monkeypatch.delattr(vector.os, "sched_getaffinity", raising=False)  # not Linux
    monkeypatch.setattr(vector.os, "cpu_count", lambda: 4)
    assert vector.available_cores() == 4
    monkeypatch.setattr(vector.os, "cpu_count", lambda: None)  # unknown
    assert vector.available_cores() == 1


def test_a_list_of_seeds_seeds_each_environment_as_a_single_env_would(batch) -> None:  # type: ignore[no-untyped-def]
    obs, _ = batch.reset(seed=[5, 11, 7])
    for row, seed in zip(obs, (5, 11, 7), strict=True):
        single = RehabCircleV1Env(**KW)
        np.testing.assert_array_equal(row, single.reset(seed=seed)[0])
    # the generators themselves: the next draw of each is a single env's next draw
    for env, seed in zip(batch.envs, (5, 11, 7), strict=True):
        single = RehabCircleV1Env(**KW)
        single.reset(seed=seed)
        assert env.np_random.random() == single.np_random.random()
    with pytest.raises(ValueError) as info:
        batch.reset(seed=[1, 2])
    assert str(info.value) == "seed must be None, an int or 3 seeds, got 2"


def test_reset_options_reach_every_reset_environment(batch) -> None:  # type: ignore[no-untyped-def]
    batch.reset(seed=0, options={"patient": "train-004"})
    assert batch.get_attr("patient")[0].patient_id == "train-004"
    assert [p.patient_id for p in batch.get_attr("patient")] == ["train-004"] * 3
    mask = np.array([False, True, False])
    batch.reset(seed=0, options={"patient": "train-002", "reset_mask": mask})
    assert [p.patient_id for p in batch.get_attr("patient")] == [
        "train-004",
        "train-002",
        "train-004",
    ]


@pytest.mark.parametrize(
    "mask",
    [
        np.array([True, True]),  # bool, one short
        np.array([1, 1, 1]),  # the right shape, not bool
        np.zeros(3, np.bool_),  # nothing to reset
    ],
)
def test_a_reset_mask_must_be_one_bool_per_environment_with_one_true(batch, mask) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(
        ValueError, match=r"must be a bool array of shape \(3,\) with at least one True"
    ):
        batch.reset(options={"reset_mask": mask})


def test_stepping_a_finished_environment_without_autoreset_says_what_to_do() -> None:
    vec = RehabCircleVectorEnv(
        2, env_class=RehabCircleV1Env, threads=1, autoreset_mode="Disabled",
        max_episode_steps=1, **KW,
    )  # fmt: skip
    try:
        vec.reset(seed=0)
        _, _, _, truncated, _ = vec.step(np.zeros((2, 3), np.float32))
        assert truncated.all()
        with pytest.raises(RuntimeError) as info:
            vec.step(np.zeros((2, 3), np.float32))
        assert str(info.value) == (
            "with autoreset_mode Disabled, reset the finished environments "
            "(reset(options={'reset_mask': ...})) before stepping again"
        )
    finally:
        vec.close()


def test_close_stops_the_threads_and_closes_every_environment() -> None:
    vec = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, threads=2, **KW)
    closed = []
    for i, env in enumerate(vec.envs):
        env.close = lambda i=i: closed.append(i)  # type: ignore[method-assign]
    vec.reset(seed=0)
    vec.step(np.zeros((2, 3), np.float32))  # the intervals run on the threads
    workers = vec._workers
    assert workers is not None and all(t.is_alive() for t in workers.threads)
    vec.close()
    assert vec._workers is None and not any(t.is_alive() for t in workers.threads)
    assert closed == [0, 1]
    # a batch whose __init__ refused its arguments has neither workers nor envs: closing
    # it (as __del__ does) is quiet
    half_built = RehabCircleVectorEnv.__new__(RehabCircleVectorEnv)
    half_built.close_extras()


def test_the_vector_entry_points_default_to_one_environment() -> None:
    for make in (vector.make_v0, vector.make_v1):
        vec = make(patients="default", session_s=1.0)
        try:
            assert vec.num_envs == 1 and len(vec.envs) == 1
        finally:
            vec.close()


def test_a_batch_defaults_to_one_environment_and_runs_its_intervals_on_threads_threads() -> None:
    vec = RehabCircleVectorEnv(env_class=RehabCircleV1Env, **KW)
    try:
        assert vec.num_envs == 1 and len(vec.envs) == 1
    finally:
        vec.close()
    vec = RehabCircleVectorEnv(3, env_class=RehabCircleV1Env, threads=2, **KW)
    try:
        vec.reset(seed=0)
        vec.step(np.zeros((3, 3), np.float32))
        # the calling thread runs one share, so there is one worker fewer than threads
        assert vec._workers is not None and len(vec._workers.threads) == 1
        names = {t.name for t in vec._workers.threads}
        assert names and all(n.startswith("rehab_gym_") for n in names)
    finally:
        vec.close()


def test_one_thread_runs_the_intervals_in_the_calling_thread() -> None:
    vec = RehabCircleVectorEnv(3, env_class=RehabCircleV1Env, threads=1, **KW)
    try:
        vec.reset(seed=0)
        vec.step(np.zeros((3, 3), np.float32))
        assert vec._workers is None  # no worker was started
    finally:
        vec.close()


def test_step_each_wants_one_action_per_chosen_environment(batch) -> None:  # type: ignore[no-untyped-def]
    batch.reset(seed=0)
    with pytest.raises(ValueError) as info:
        batch.step_each(np.zeros((3, 3), np.float32), which=[0, 2])
    assert str(info.value) == "actions must have one row per environment (2), got shape (3, 3)"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"num_envs": 2.5}, "num_envs must be a positive integer, got 2.5"),
        ({"num_envs": "3"}, "num_envs must be a positive integer, got '3'"),
        ({"num_envs": True}, "num_envs must be a positive integer, got True"),
        ({"num_envs": 2, "threads": 1.5}, "threads must be a positive integer, got 1.5"),
        ({"num_envs": 2, "threads": True}, "threads must be a positive integer, got True"),
        (
            {"num_envs": 2, "max_episode_steps": 2.5},
            "max_episode_steps must be None or a positive integer, got 2.5",
        ),
        (
            {"num_envs": 2, "max_episode_steps": True},
            "max_episode_steps must be None or a positive integer, got True",
        ),
        (
            {"num_envs": 2, "autoreset_mode": "Later"},
            "autoreset_mode must be one of NextStep, SameStep, Disabled, got 'Later'",
        ),
    ],
)
def test_arguments_that_are_not_whole_numbers_or_modes_are_refused(kwargs, message) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError) as info:
        RehabCircleVectorEnv(env_class=RehabCircleV1Env, **KW, **kwargs)
    assert str(info.value) == message


def test_the_autoreset_mode_may_be_gymnasiums_enum() -> None:
    from gymnasium.vector import AutoresetMode  # gymnasium >= 1.1, as the project locks

    mode = AutoresetMode.SAME_STEP
    vec = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, autoreset_mode=mode, **KW)
    try:
        assert vec.autoreset_mode == mode and vec.metadata["autoreset_mode"] == mode
    finally:
        vec.close()


# -- the SB3 adapter (agents/vec_env.py) -------------------------------------------------


def test_the_sb3_adapters_spaces_monitor_flag_and_message() -> None:
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    from rehab_gym.agents.vec_env import BatchedVecEnv

    venv = BatchedVecEnv.make(RehabCircleV1Env, 2, threads=1, **KW)
    assert venv.monitor is True and venv.env_is_wrapped(Monitor) == [True, True]
    assert venv.action_space == venv.batch.single_action_space
    assert venv.observation_space == venv.batch.single_observation_space
    assert venv.env_is_wrapped(Monitor, indices=[1]) == [True]
    # wrapped in nothing else (Monitor is a gym.Wrapper, so that one is True, as in SB3)
    assert venv.env_is_wrapped(gym.wrappers.TimeLimit) == [False, False]
    assert BatchedVecEnv(RehabCircleVectorEnv(1, env_class=RehabCircleV1Env, **KW)).monitor
    bare = BatchedVecEnv.make(RehabCircleV1Env, 2, monitor=False, threads=1, **KW)
    assert bare.monitor is False and bare.env_is_wrapped(Monitor) == [False, False]
    with pytest.raises(TypeError) as err:
        BatchedVecEnv(object())  # type: ignore[arg-type]
    assert str(err.value).endswith(".unwrapped), got object")
    venv.close()
    bare.close()


def test_the_sb3_adapter_needs_step_async_before_each_step_wait() -> None:
    from rehab_gym.agents.vec_env import BatchedVecEnv

    venv = BatchedVecEnv.make(RehabCircleV1Env, 2, threads=1, **KW)
    venv.reset()
    for _ in range(2):  # before the first step, and again after one
        with pytest.raises(RuntimeError) as err:
            venv.step_wait()
        assert str(err.value) == "step_async() must come before step_wait()"
        venv.step_async(np.zeros((2, 3), np.float32))
        venv.step_wait()
    venv.close()


def test_the_sb3_adapters_options_reach_the_next_reset_only() -> None:
    from rehab_gym.agents.vec_env import BatchedVecEnv

    venv = BatchedVecEnv.make(RehabCircleV1Env, 2, threads=1, patients="test", session_s=1.0)
    venv.seed(0)
    venv.set_options({"patient": "test-003"})
    venv.reset()
    assert [info["patient"] for info in venv.reset_infos] == ["test-003", "test-003"]
    venv.seed(0)
    venv.reset()
    assert [info["patient"] for info in venv.reset_infos] != ["test-003", "test-003"]
    venv.close()


def test_the_sb3_adapters_episode_time_is_monitors() -> None:
    """``t``: seconds since the adapter was built, rounded to 6 digits, as SB3's Monitor
    writes it."""
    import time

    from rehab_gym.agents.vec_env import BatchedVecEnv

    before = time.time()
    venv = BatchedVecEnv.make(RehabCircleV1Env, 1, threads=1, patients="default", session_s=0.3)
    venv.reset()
    for _ in range(3):
        venv.step_async(np.zeros((1, 3), np.float32))
        *_, infos = venv.step_wait()
    elapsed = time.time() - before
    t = infos[0]["episode"]["t"]
    assert isinstance(t, float) and 0.0 < t <= elapsed
    assert abs(t * 1e6 - round(t * 1e6)) < 1e-3  # 6 digits
    venv.close()


def test_the_sb3_adapters_attributes_and_methods_reach_the_indices_asked() -> None:
    from rehab_gym.agents.vec_env import BatchedVecEnv

    venv = BatchedVecEnv.make(RehabCircleV1Env, 3, threads=1, **KW)
    venv.set_attr("label", "b", indices=[1])
    venv.set_attr("label", "a", indices=[0, 2])
    assert venv.get_attr("label", indices=[1]) == ["b"]
    assert venv.get_attr("label") == ["a", "b", "a"]
    (obs, _), *rest = venv.env_method("reset", indices=[2], seed=3)
    assert rest == []
    fresh_env = RehabCircleV1Env(**KW)
    fresh, _ = fresh_env.reset(seed=3)
    np.testing.assert_array_equal(obs, fresh)
    # the keyword reached the env: its generator is the one seed 3 gives
    state = venv.get_attr("np_random", indices=[2])[0].bit_generator.state
    assert state == fresh_env.np_random.bit_generator.state
    venv.close()
