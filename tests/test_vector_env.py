"""The batched vector env (rehab_gym.envs.vector) and its SB3 adapter (agents/vec_env.py).

The expectations come from independent implementations: gymnasium's own
``SyncVectorEnv`` over ``gym.make`` environments, and SB3's ``DummyVecEnv`` over the
single environments. Short sessions make every run cross episode boundaries.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

import rehab_gym  # noqa: F401  (registers the environments)
from rehab_gym.compiled import handover
from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
from rehab_gym.envs.vector import RehabCircleVectorEnv

#: a lost hand-over between the batch's threads fails its test in minutes, not never
pytestmark = pytest.mark.wall_limit(300)

AutoresetMode = pytest.importorskip("gymnasium.vector").AutoresetMode
KW = {"patients": "train", "session_s": 0.5}  # 5 decisions: episodes end within a test


def _actions(space: gym.Space, n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1, 1, space.shape).astype(np.float32) for _ in range(n)]


def _same_infos(a: dict, b: dict, path: str = "") -> None:
    assert set(a) == set(b), f"{path}: {set(a) ^ set(b)}"
    for k in a:
        if isinstance(a[k], dict):
            _same_infos(a[k], b[k], f"{path}.{k}")
        elif k == "final_obs":
            for x, y in zip(a[k], b[k], strict=True):
                assert (x is None and y is None) or np.array_equal(x, y), f"{path}.{k}"
        else:
            x, y = np.asarray(a[k]), np.asarray(b[k])
            assert x.dtype == y.dtype and x.shape == y.shape, f"{path}.{k}: {x!r} != {y!r}"
            if x.dtype == object:
                assert [np.asarray(v).tolist() for v in x] == [np.asarray(v).tolist() for v in y]
            else:
                assert np.array_equal(x, y), f"{path}.{k}: {x} != {y}"


@pytest.mark.parametrize("env_id", ["RehabCircle-v0", "RehabCircle-v1"])
@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_make_vec_equals_gymnasiums_sync_vector_env_bit_for_bit(env_id, mode) -> None:
    """3 sessions on 2 threads against gymnasium's SyncVectorEnv of gym.make envs: every
    observation, reward, flag and info, through two autoresets."""
    _compare_with_sync(env_id, mode, KW)


def test_make_vec_with_sensor_faults_equals_gymnasiums_sync_vector_env_bit_for_bit() -> None:
    """The same with the armband's faults on: each interval's faults are drawn from the
    session's plan on the calling thread, before the compiled calls."""
    _compare_with_sync("RehabCircle-v1", "NextStep", {**KW, "faults": "mild"})


def _two_of_v1(kw: dict) -> tuple[gym.vector.VectorEnv, gym.vector.VectorEnv]:
    """Two ``RehabCircle-v1`` sessions with ``kw``, batched and in gymnasium's
    ``SyncVectorEnv``."""
    batched = gym.make_vec(
        "RehabCircle-v1", num_envs=2, vectorization_mode="vector_entry_point", **kw
    )
    return batched, gym.make_vec("RehabCircle-v1", num_envs=2, vectorization_mode="sync", **kw)


def _compare_with_sync(env_id: str, mode: str, kw: dict) -> None:
    batched = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point",
                           autoreset_mode=mode, threads=2, **kw)  # fmt: skip
    sync = gym.make_vec(env_id, num_envs=3, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode(mode)}, **kw)  # fmt: skip
    assert isinstance(batched.unwrapped, RehabCircleVectorEnv)
    assert batched.unwrapped.threads == 2
    assert batched.metadata["autoreset_mode"] == AutoresetMode(mode)
    assert batched.observation_space == sync.observation_space
    assert batched.action_space == sync.action_space
    o1, i1 = batched.reset(seed=11)
    o2, i2 = sync.reset(seed=11)
    assert np.array_equal(o1, o2)
    _same_infos(i1, i2)
    ends = 0
    for a in _actions(batched.action_space, 13):
        r1, r2 = batched.step(a), sync.step(a)
        for x, y in zip(r1[:4], r2[:4], strict=True):
            assert np.array_equal(x, y)
            assert x.dtype == y.dtype
        _same_infos(r1[4], r2[4])
        ends += int(r1[2].sum())  # sessions end by terminating
    assert ends >= 6  # every environment's episode ended at least twice
    batched.close()
    sync.close()


def test_the_batchs_infos_are_gymnasiums_add_info_key_for_key() -> None:
    """The batch's own ``_add_info`` against gymnasium's ``VectorEnv._add_info``, on
    infos that reach each of its branches: Python and numpy scalars, arrays, lists,
    strings, ``None``, nested dicts, ``final_obs``, and keys that only some
    environments report (their masks). Same keys, dtypes, shapes, values and masks."""
    venv = RehabCircleVectorEnv(3, env_class=RehabCircleEnv, threads=1, **KW)
    infos = [
        {"a": 1.5, "n": 3, "flag": True, "f32": np.float32(0.25), "vec": np.arange(3.0),
         "xyz": [1.0, 2.0, 3.0], "name": "p1", "none": None,
         "terms": {"x": 0.5, "deep": {"y": np.int16(7)}}, "final_obs": np.ones(2)},
        {"a": -2.0, "terms": {"x": 1.5}, "only_here": np.zeros((2, 2), np.float32)},
        {"n": 4, "flag": False, "vec": np.arange(3.0) + 1, "name": "p3",
         "terms": {"deep": {"y": np.int16(-1)}}, "final_obs": None},
    ]  # fmt: skip
    for order in ([0, 1, 2], [2, 0, 1], [1]):
        ours: dict = {}
        theirs: dict = {}
        for i in order:
            ours = venv._add_info(ours, infos[i], i)
            theirs = gym.vector.VectorEnv._add_info(venv, theirs, infos[i], i)
        _same_infos(ours, theirs)
        assert any(k.startswith("_") for k in theirs)  # the masks were compared too
    venv.close()


def test_a_time_limit_given_to_make_vec_truncates_as_timelimit_does() -> None:
    """The registration sets no ``max_episode_steps`` (a session ends itself), so
    ``make_vec`` gives the batch none; one given to ``make_vec`` truncates where
    gymnasium's TimeLimit would."""
    assert gym.spec("RehabCircle-v1").max_episode_steps is None
    venv = gym.make_vec("RehabCircle-v1", num_envs=2, vectorization_mode="vector_entry_point")
    assert venv.unwrapped.max_episode_steps is None
    venv.close()
    batched, sync = _two_of_v1({"patients": "default", "session_s": 1.0, "max_episode_steps": 3})
    batched.reset(seed=0)
    sync.reset(seed=0)
    flags = []
    for a in _actions(batched.action_space, 8):
        r1, r2 = batched.step(a), sync.step(a)
        assert np.array_equal(r1[0], r2[0]) and np.array_equal(r1[3], r2[3])
        flags.append(bool(r1[3][0]))
    assert flags == [False, False, True, False, False, False, True, False]


def test_a_reset_called_through_call_starts_the_step_count_again_as_sync() -> None:
    """``call("reset")`` resets each environment as ``SyncVectorEnv``'s does: its
    ``TimeLimit`` counts the episode's steps from 0 again, mid-episode or with an
    autoreset pending (which then still resets it, as there)."""
    batched, sync = _two_of_v1({"patients": "default", "session_s": 1.0, "max_episode_steps": 4})
    batched.reset(seed=3)
    sync.reset(seed=3)
    actions = _actions(batched.action_space, 14, seed=1)
    flags = []
    for k, a in enumerate(actions):
        if k in (2, 6):  # mid-episode, and with the autoreset of step 5's end pending
            ours, theirs = batched.call("reset", seed=11 + k), sync.call("reset", seed=11 + k)
            for (o1, _), (o2, _) in zip(ours, theirs, strict=True):
                assert np.array_equal(o1, o2)
        r1, r2 = batched.step(a), sync.step(a)
        for p, q in zip(r1[:4], r2[:4], strict=True):
            assert np.array_equal(p, q)
        flags.append(bool(r1[3][0]))
    assert flags == [False, False, False, False, False, True, False, False, False, False,
                     True, False, False, False]  # fmt: skip
    batched.close()
    sync.close()


def test_the_batchs_generators_are_its_environments_as_syncs() -> None:
    """``np_random_seed`` and ``np_random`` are the environments' own, as
    ``SyncVectorEnv`` gives them (the seeds ``reset(seed=s)`` handed out)."""
    batched, sync = _two_of_v1(KW)
    batched.reset(seed=42)
    sync.reset(seed=42)
    assert batched.np_random_seed == sync.np_random_seed == (42, 43)
    assert [g.integers(1 << 30) for g in batched.np_random] == [
        g.integers(1 << 30) for g in sync.np_random
    ]
    batched.close()
    sync.close()


def test_threads_do_not_change_the_sessions() -> None:
    runs = []
    for threads in (1, 2):
        venv = RehabCircleVectorEnv(
            4, env_class=RehabCircleV1Env, threads=threads, autoreset_mode="SameStep", **KW
        )
        obs, _ = venv.reset(seed=3)
        out = [(obs, {})]
        for a in _actions(venv.action_space, 7, seed=1):
            obs, reward, _, _, info = venv.step(a)
            out.append((np.concatenate([obs.ravel(), reward]), info))
        runs.append(out)
        venv.close()
    for (x, i), (y, j) in zip(*runs, strict=True):
        assert np.array_equal(x, y)
        _same_infos(i, j)


_RUN_IN_TURN = handover.run_in_turn  # the original (a test may record more than one batch)


def _record_threads(
    venv: RehabCircleVectorEnv,
    monkeypatch,
    delay_s: dict | None = None,
    fail: dict | None = None,
) -> dict:
    """Make each environment's compiled call note, once it has run, the thread that ran
    it; ``delay_s`` maps an environment to seconds its call sleeps first (out of its
    thread's turn at Python, as a long interval is), ``fail`` to the exception its call
    raises then, instead of running. The calls are ``run_job`` of an interval's job on
    one thread, and :func:`rehab_gym.compiled.handover.run_in_turn` (which takes the
    job's arguments) on the batch's threads."""
    import threading
    import time

    from rehab_gym.envs import session_env, vector

    owner = {
        id(env.session._buffers(env.ticks_per_decision).initial): i
        for i, env in enumerate(venv.envs)
    }
    ran: dict[int, int] = {}
    inner_job = session_env.run_job

    def noted(args, call, turn=None, slot=0):  # type: ignore[no-untyped-def]
        i = owner[id(args[1])]  # run_interval's ``initial``
        if delay_s and i in delay_s:
            if turn is not None:
                turn[slot] = 0
            time.sleep(delay_s[i])
            if turn is not None:
                turn[slot] = 1
        if fail and i in fail:
            raise fail[i]
        out = call()
        ran[i] = threading.get_ident()
        return out

    def run_job(job):  # type: ignore[no-untyped-def]
        return noted(job.args, lambda: inner_job(job))

    def run_in_turn(turn, slot, turns, *args):  # type: ignore[no-untyped-def]
        return noted(args, lambda: _RUN_IN_TURN(turn, slot, turns, *args), turn, slot)

    monkeypatch.setattr(vector, "run_job", run_job)
    monkeypatch.setattr(vector.handover, "run_in_turn", run_in_turn)
    return ran


def test_each_environment_runs_on_one_of_the_batchs_threads(monkeypatch) -> None:
    """4 environments on 2 threads, 5 on 3: every environment's interval runs once, on
    the calling thread or one of the workers, and every thread of the batch takes part;
    1 thread: all on the calling thread."""
    import threading

    for n, threads in ((4, 2), (5, 3), (4, 1)):
        venv = RehabCircleVectorEnv(n, env_class=RehabCircleV1Env, threads=threads, **KW)
        venv.reset(seed=0)
        ran = _record_threads(venv, monkeypatch, delay_s={i: 0.05 for i in range(n)})
        venv.step(np.zeros((n, 3), np.float32))
        workers = {t.ident for t in venv._workers.threads} if threads > 1 else set()
        assert sorted(ran) == list(range(n))
        assert set(ran.values()) == {threading.get_ident()} | workers
        assert [e.session.time for e in venv.envs] == pytest.approx([0.1] * n)
        venv.close()


def test_a_thread_held_by_a_long_interval_leaves_the_rest_to_the_others(monkeypatch) -> None:
    """The step's environments form one queue: while one thread runs a long interval
    (environment 0's, 0.5 s), the other thread takes every other environment (fixed
    shares of two and two would leave one to the held thread), and the sessions are
    those of one thread."""
    actions = np.zeros((4, 3), np.float32)
    venv = RehabCircleVectorEnv(4, env_class=RehabCircleV1Env, threads=2, **KW)
    venv.reset(seed=0)
    ran = _record_threads(venv, monkeypatch, delay_s={0: 0.5})
    got = venv.step_each(actions)
    venv.close()
    assert ran[1] == ran[2] == ran[3] != ran[0]
    monkeypatch.undo()
    _same_steps(got, _on_one_thread(4, lambda v: v.step_each(actions)))


@pytest.mark.parametrize("failing", [0, 1])
def test_an_error_on_any_thread_reaches_the_caller_after_every_thread(monkeypatch, failing) -> None:
    """No environment is left mid-interval: when one environment's compiled call raises
    (a ``BaseException``, which ``run_job`` passes on), the step still waits for the
    other environment's interval, on the other thread, before the error reaches the
    caller."""
    venv = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, threads=2, **KW)
    venv.reset(seed=0)
    other = 1 - failing
    ran = _record_threads(
        venv,
        monkeypatch,
        delay_s={failing: 0.05, other: 0.3},
        fail={failing: _Interrupt("it failed")},
    )
    with pytest.raises(_Interrupt, match="it failed"):
        venv.step(np.zeros((2, 3), np.float32))
    assert other in ran  # the other environment had finished its interval
    venv.close()


def test_after_an_error_no_environment_is_begun(monkeypatch) -> None:
    """4 environments on 2 threads, environment 0's call failing after 0.05 s and 1's
    taking 0.3 s: the error stops the queue, so 2 and 3 are not begun (their sessions
    have not moved) and the error reaches the caller."""
    venv = RehabCircleVectorEnv(4, env_class=RehabCircleV1Env, threads=2, **KW)
    venv.reset(seed=0)
    _record_threads(venv, monkeypatch, delay_s={0: 0.05, 1: 0.3}, fail={0: KeyboardInterrupt()})
    with pytest.raises(KeyboardInterrupt):
        venv.step(np.zeros((4, 3), np.float32))
    assert [e.session.time for e in venv.envs] == pytest.approx([0.0, 0.1, 0.0, 0.0])
    venv.close()


class _Interrupt(BaseException):
    """What reaches the caller from a compiled call: ``run_job`` returns an ``Exception``
    for the environment to end its session on, but passes anything else on."""


def _step_within(venv: RehabCircleVectorEnv, actions: np.ndarray, timeout_s: float = 30.0):
    """``venv.step(actions)`` on a thread of its own: its returns, or a failure if it has
    not returned within ``timeout_s`` (a lost hand-over would otherwise hang the test)."""
    import threading

    out: list = []
    thread = threading.Thread(target=lambda: out.append(venv.step(actions)), daemon=True)
    thread.start()
    thread.join(timeout_s)
    assert out, f"the step did not return within {timeout_s} s"
    return out[0]


def test_workers_that_fell_asleep_wake_for_the_next_step() -> None:
    """Between two steps the workers spin, then sleep; a step after they sleep still
    hands them their shares, and the sessions are those of one thread."""
    import time

    runs = []
    for threads in (1, 2):
        venv = RehabCircleVectorEnv(3, env_class=RehabCircleV1Env, threads=threads, **KW)
        obs, _ = venv.reset(seed=5)
        out = [obs]
        for k, a in enumerate(_actions(venv.action_space, 4, seed=2)):
            if threads > 1 and k > 0:
                deadline = time.monotonic() + 10.0
                while not all(venv._workers.asleep) and time.monotonic() < deadline:
                    time.sleep(0.01)
                assert all(venv._workers.asleep)  # the hand-over finds them asleep
            obs, reward, *_ = _step_within(venv, a)
            out.append(np.concatenate([obs.ravel(), reward]))
        runs.append(out)
        venv.close()
    for x, y in zip(*runs, strict=True):
        assert np.array_equal(x, y)


def test_a_worker_woken_for_a_step_is_marked_awake_again(monkeypatch) -> None:
    """A worker that slept and was woken for a step clears its mark, so the next step
    hands over by the flags alone rather than waking it through the condition. (The
    spinning after the step is made to last, so that it cannot fall asleep again.)"""
    import time

    from rehab_gym.envs import vector

    venv = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, threads=2, **KW)
    venv.reset(seed=0)
    venv.step(np.zeros((2, 3), np.float32))
    deadline = time.monotonic() + 10.0
    while not all(venv._workers.asleep) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert venv._workers.asleep == [True]
    monkeypatch.setattr(vector, "SPIN_TURNS", 2**62)
    _step_within(venv, np.zeros((2, 3), np.float32))
    assert venv._workers.asleep == [False]
    venv.close()  # the spinning worker sees the stop and ends


def test_a_compiled_call_numba_refuses_fails_that_session_alone(monkeypatch) -> None:
    """A call numba refuses before it runs (as one with arguments it cannot type would)
    ends that session with the error, on whichever thread ran it; the step returns and
    the other session goes on."""
    inner = handover.run_in_turn

    venv = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, threads=2, **KW)
    venv.reset(seed=0)
    refused = id(venv.envs[0].session._buffers(venv.envs[0].ticks_per_decision).initial)

    def refuse(turn, slot, turns, *args):  # type: ignore[no-untyped-def]
        if id(args[1]) == refused:  # run_interval's ``initial``
            raise TypeError("no matching definition")
        return inner(turn, slot, turns, *args)

    monkeypatch.setattr(handover, "run_in_turn", refuse)
    _, _, terminated, _, info = _step_within(venv, np.zeros((2, 3), np.float32))
    assert list(terminated) == [True, False]
    assert info["termination_reason"][0] == "simulation failed: TypeError: no matching definition"
    assert venv.envs[1].session.time == pytest.approx(0.1)
    venv.close()


def test_closing_or_dropping_a_batch_stops_its_threads() -> None:
    import gc

    threads = []
    for close in (True, False):
        venv = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, threads=2, **KW)
        venv.reset(seed=0)
        venv.step(np.zeros((2, 3), np.float32))
        (thread,) = venv._workers.threads
        assert thread.is_alive()
        if close:
            venv.close()
        else:
            del venv
            gc.collect()
        thread.join(10.0)
        threads.append(thread.is_alive())
    assert threads == [False, False]


def _slow_job(venv: RehabCircleVectorEnv, monkeypatch, slow: int, wait) -> None:  # type: ignore[no-untyped-def]
    """Make environment ``slow``'s compiled call run ``wait()`` first (on the thread that
    runs it, out of its turn at Python); the other calls are unchanged."""
    from rehab_gym.envs import session_env, vector

    target = id(venv.envs[slow].session._buffers(venv.envs[slow].ticks_per_decision).initial)
    inner_job, inner_turn = session_env.run_job, _RUN_IN_TURN

    def run_job(job):  # type: ignore[no-untyped-def]
        if id(job.args[1]) == target:  # run_interval's ``initial``
            wait()
        return inner_job(job)

    def run_in_turn(turn, slot, turns, *args):  # type: ignore[no-untyped-def]
        if id(args[1]) == target:
            turn[slot] = 0
            wait()
            turn[slot] = 1
        return inner_turn(turn, slot, turns, *args)

    monkeypatch.setattr(vector, "run_job", run_job)
    monkeypatch.setattr(vector.handover, "run_in_turn", run_in_turn)


def _on_one_thread(n: int, step):  # type: ignore[no-untyped-def]
    """``step(venv)`` of a batch of ``n`` on one thread, reset with seed 0: the reference
    for the same step on threads."""
    venv = RehabCircleVectorEnv(n, env_class=RehabCircleV1Env, threads=1, **KW)
    venv.reset(seed=0)
    out = step(venv)
    venv.close()
    return out


def _same_steps(a: list, b: list) -> None:  # type: ignore[type-arg]
    assert len(a) == len(b)
    for (obs, reward, term, trunc, info), (obs2, reward2, term2, trunc2, info2) in zip(
        a, b, strict=True
    ):
        assert np.array_equal(obs, obs2) and (reward, term, trunc) == (reward2, term2, trunc2)
        assert info.keys() == info2.keys()


def test_a_step_waits_for_every_worker_not_only_the_first(monkeypatch) -> None:
    """3 environments on 3 threads: the calling thread begins its wait late, after the
    first worker's share has ended, and the second worker's ends later still. The step
    returns every environment's step, as one thread gives them (a wait that ended with
    the first worker it found done would return before the second)."""
    import time

    from rehab_gym.envs import vector

    actions = np.zeros((3, 3), np.float32)
    venv = RehabCircleVectorEnv(3, env_class=RehabCircleV1Env, threads=3, **KW)
    venv.reset(seed=0)
    _slow_job(venv, monkeypatch, 2, lambda: time.sleep(0.6))

    wait = vector._Workers._wait

    def linger_then_wait(workers, step):  # type: ignore[no-untyped-def]
        time.sleep(0.3)  # the shares are posted: the first worker is done meanwhile
        return wait(workers, step)

    monkeypatch.setattr(vector._Workers, "_wait", linger_then_wait)
    got = _step_within(venv, actions)
    venv.close()
    monkeypatch.undo()
    expected = _on_one_thread(3, lambda v: v.step(actions))
    for x, y in zip(got[:4], expected[:4], strict=True):
        assert np.array_equal(x, y)


def test_the_calling_thread_says_it_sleeps_so_a_worker_wakes_it(monkeypatch) -> None:
    """A worker's interval that outlasts the calling thread's spinning finds the calling
    thread marked asleep (the worker then wakes it, rather than the calling thread
    polling); once the step has returned the mark is gone. (The calling thread's own
    call lasts 0.2 s, so that the worker takes the other environment.)"""
    import time

    venv = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, threads=2, **KW)
    venv.reset(seed=0)
    seen: list[bool] = []
    slot_of_caller: list[int] = []

    def until_the_caller_sleeps(turn, slot, turns, *args):  # type: ignore[no-untyped-def]
        turn[slot] = 0
        if slot == 0:
            time.sleep(0.2)
        else:  # a worker's call
            deadline = time.monotonic() + 10.0
            while not venv._workers.caller_asleep and time.monotonic() < deadline:
                time.sleep(0.005)
            seen.append(venv._workers.caller_asleep)
            slot_of_caller.append(int(turn[0]))
        turn[slot] = 1
        return _RUN_IN_TURN(turn, slot, turns, *args)

    monkeypatch.setattr(handover, "run_in_turn", until_the_caller_sleeps)
    _step_within(venv, np.zeros((2, 3), np.float32))
    assert seen == [True]
    # asleep, the calling thread is out of Python: a worker's turn does not wait for it
    assert slot_of_caller == [0]
    assert venv._workers.caller_asleep is False
    venv.close()


def _own_slot() -> int:
    """The slot of the turns at Python of the thread that calls this: worker ``k``'s
    thread is named ``rehab_gym_{k + 1}`` and has slot ``k + 1``; the stepping thread
    has slot 0."""
    import threading

    name = threading.current_thread().name
    return int(name.rsplit("_", 1)[1]) if name.startswith("rehab_gym_") else 0


def test_each_thread_runs_its_python_in_its_own_turn(monkeypatch) -> None:
    """While a thread runs an environment's Python (the path before the interval, the
    score after it), its own slot of the turns is set, so that another thread's turn
    waits for it, and its compiled calls run as that slot: in a first step, and in a
    step after the workers fell asleep (each, woken, takes its turn again). 6
    environments on 3 threads, every thread taking part in both steps."""
    import time

    from rehab_gym.envs import vector

    venv = RehabCircleVectorEnv(6, env_class=RehabCircleV1Env, threads=3, **KW)
    venv.reset(seed=0)
    in_python: list[tuple[int, int]] = []  # (own slot, that slot's value)
    ran_as: list[tuple[int, int]] = []  # (own slot, the slot its compiled call ran as)
    begin, finish = RehabCircleV1Env._begin_step, RehabCircleV1Env._finish_step

    def noted(inner):  # type: ignore[no-untyped-def]
        def part(env, *args):  # type: ignore[no-untyped-def]
            own = _own_slot()
            in_python.append((own, int(venv._workers.turn[own])))
            return inner(env, *args)

        return part

    def run_in_turn(turn, slot, turns, *args):  # type: ignore[no-untyped-def]
        ran_as.append((_own_slot(), slot))
        time.sleep(0.05)  # a longer interval, so that every thread takes some
        return _RUN_IN_TURN(turn, slot, turns, *args)

    monkeypatch.setattr(RehabCircleV1Env, "_begin_step", noted(begin))
    monkeypatch.setattr(RehabCircleV1Env, "_finish_step", noted(finish))
    monkeypatch.setattr(vector.handover, "run_in_turn", run_in_turn)
    for step in range(2):
        if step:
            deadline = time.monotonic() + 10.0
            while not all(venv._workers.asleep) and time.monotonic() < deadline:
                time.sleep(0.01)
            assert all(venv._workers.asleep)
        in_python.clear()
        ran_as.clear()
        venv.step(np.zeros((6, 3), np.float32))
        assert len(in_python) == 12 and len(ran_as) == 6
        assert {own for own, _ in ran_as} == {0, 1, 2}
        assert in_python == [(own, 1) for own, _ in in_python]
        assert ran_as == [(own, own) for own, _ in ran_as]
    venv.close()


def test_closing_a_batch_raises_nothing_on_its_threads(monkeypatch) -> None:
    """Each worker, told to stop, clears its slot and ends without an exception (one
    would go to ``threading.excepthook``, and the worker end with it)."""
    import threading

    raised: list[BaseException | None] = []
    monkeypatch.setattr(threading, "excepthook", lambda args: raised.append(args.exc_value))
    venv = RehabCircleVectorEnv(3, env_class=RehabCircleV1Env, threads=3, **KW)
    venv.reset(seed=0)
    venv.step(np.zeros((3, 3), np.float32))
    workers = venv._workers
    venv.close()
    assert not any(t.is_alive() for t in workers.threads)
    assert raised == []
    assert list(workers.turn[1:]) == [0, 0]


def test_fewer_environments_than_threads_leave_a_worker_idle() -> None:
    """Two of three environments stepped on three threads: the batch has its two
    workers, one of which finds nothing left to take; the two steps are those of one
    thread."""
    actions = np.zeros((2, 3), np.float32)
    venv = RehabCircleVectorEnv(3, env_class=RehabCircleV1Env, threads=3, **KW)
    venv.reset(seed=0)
    got = venv.step_each(actions, which=[0, 2])
    assert venv._workers is not None and len(venv._workers.threads) == 2
    assert [e.session.time for e in venv.envs] == pytest.approx([0.1, 0.0, 0.1])
    venv.close()
    _same_steps(got, _on_one_thread(3, lambda v: v.step_each(actions, which=[0, 2])))


def test_a_worker_found_dead_is_named_in_the_error() -> None:
    from rehab_gym.envs.vector import _Workers

    workers = _Workers(2)
    assert [t.name for t in workers.threads] == ["rehab_gym_1", "rehab_gym_2"]
    workers.stop()
    with pytest.raises(RuntimeError, match="the batch's worker rehab_gym_1 stopped"):
        workers._wait(workers.step + 1)


def test_a_batch_nobody_closed_lets_the_interpreter_exit() -> None:
    """The workers are daemon threads: a script that keeps its batch to the end and never
    closes it still exits (a non-daemon worker asleep on its condition would hold the
    interpreter's shutdown before any finaliser could stop it)."""
    import subprocess
    import sys

    script = (
        "import numpy as np\n"
        "from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env\n"
        "from rehab_gym.envs.vector import RehabCircleVectorEnv\n"
        f"venv = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, threads=2, **{KW!r})\n"
        "venv.reset(seed=0)\n"
        "venv.step(np.zeros((2, 3), np.float32))\n"
        "assert all(t.daemon for t in venv._workers.threads)\n"
        "print('stepped')\n"
    )
    try:
        run = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
        )
    except subprocess.TimeoutExpired:
        pytest.fail("the interpreter did not exit within 120 s with a batch left open")
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "stepped"


def test_stepping_one_environment_twice_in_a_step_is_refused() -> None:
    venv = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, threads=1, **KW)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"which must not name an environment twice, got \[1, 1\]"):
        venv.step_each(np.zeros((2, 3), np.float32), which=[1, 1])
    assert [e.session.time for e in venv.envs] == [0.0, 0.0]
    venv.close()


@pytest.mark.parametrize("threads", [1, 2])
def test_stepping_no_environment_returns_nothing(threads) -> None:
    venv = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, threads=threads, **KW)
    venv.reset(seed=0)
    assert venv.step_each(np.zeros((0, 3), np.float32), which=[]) == []
    assert [e.session.time for e in venv.envs] == [0.0, 0.0]
    venv.close()


def test_disabled_autoreset_resets_only_the_masked_environments() -> None:
    venv = RehabCircleVectorEnv(2, env_class=RehabCircleV1Env, autoreset_mode="Disabled",
                                patients="default", session_s=0.2)  # fmt: skip
    venv.reset(seed=0)
    a = np.zeros((2, 3), np.float32)
    venv.step(a)
    _, _, terminated, _, _ = venv.step(a)
    assert terminated.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        venv.step(a)
    time_before = venv.envs[1].session.time
    _, info = venv.reset(options={"reset_mask": np.array([True, False])})
    assert list(info["_patient"]) == [True, False]
    assert venv.envs[0].session.time == 0.0 and venv.envs[1].session.time == time_before
    with pytest.raises(RuntimeError, match="reset_mask"):  # env 1 still waits for its reset
        venv.step(a)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([False, False])})


def test_a_bad_action_for_one_environment_moves_none_of_them() -> None:
    venv = RehabCircleVectorEnv(3, env_class=RehabCircleV1Env, patients="default", session_s=1.0)
    venv.reset(seed=0)
    a = np.zeros((3, 3), np.float32)
    venv.step(a)
    before = [e.session.time for e in venv.envs], [e.command.center.copy() for e in venv.envs]
    a[2, 1] = np.nan
    a[0] = 1.0  # a move the first environment would make
    with pytest.raises(ValueError, match="finite"):
        venv.step(a)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 3), np.float32))
    assert [e.session.time for e in venv.envs] == before[0]
    assert all(
        np.array_equal(e.command.center, c) for e, c in zip(venv.envs, before[1], strict=True)
    )


def test_a_diverging_session_on_a_thread_ends_alone_and_is_charged() -> None:
    """Physics made to diverge in one environment (huge servo gains) while the others run
    on other threads: MuJoCo's warning is caught in compiled code, that environment
    terminates with its reason and a failure cost, the others go on, and it resets."""
    venv = RehabCircleVectorEnv(3, env_class=RehabCircleV1Env, threads=2,
                                patients="default", session_s=2.0)  # fmt: skip
    venv.reset(seed=0)
    a = np.zeros((3, 3), np.float32)
    _, ok, *_ = venv.step(a)
    model = venv.envs[1].session.model
    model.actuator_gainprm[:, 0] *= 1e6
    model.actuator_biasprm[:, 1] *= 1e6
    obs, reward, terminated, truncated, info = venv.step(a)
    assert list(terminated) == [False, True, False] and not truncated.any()
    assert "unstable" in info["termination_reason"][1] and list(info["_termination_reason"]) == [
        False, True, False,
    ]  # fmt: skip
    assert reward[1] < 19 * min(ok)  # at least the worst step for each of the 19 cut short
    assert np.isfinite(obs).all() and np.isfinite(reward).all()
    obs, reward, *_ = venv.step(a)  # next-step autoreset of the failed one
    assert reward[1] == 0.0 and venv.envs[1].session.time == 0.0
    assert venv.envs[0].session.time == pytest.approx(0.3)


def test_an_error_of_one_compiled_interval_ends_that_session_alone_as_a_single_envs(
    monkeypatch,
) -> None:
    """The compiled call of one environment's interval raises (as numba's arithmetic may)
    while the others run on another thread: that environment's session fails with the
    reason the same environment made with ``gym.make`` gives, and the others go on."""
    from rehab_gym.compiled import session_loop

    inner, inner_turn = session_loop.run_interval, handover.run_in_turn
    failing: list = []  # the ``initial`` array of the interval whose call raises

    def raise_for_one(*args):  # type: ignore[no-untyped-def]
        if failing and args[1] is failing[0]:
            raise ZeroDivisionError("division by zero")
        return inner(*args)

    def raise_for_one_in_turn(turn, slot, turns, *args):  # type: ignore[no-untyped-def]
        if failing and args[1] is failing[0]:
            turn[slot] = 0  # as the call would, before it raised
            raise ZeroDivisionError("division by zero")
        return inner_turn(turn, slot, turns, *args)

    monkeypatch.setattr(session_loop, "run_interval", raise_for_one)  # one environment's
    monkeypatch.setattr(handover, "run_in_turn", raise_for_one_in_turn)  # the batch's
    reason = "simulation failed: ZeroDivisionError: division by zero"
    venv = RehabCircleVectorEnv(3, env_class=RehabCircleV1Env, threads=2, **KW)
    venv.reset(seed=0)
    a = np.zeros((3, 3), np.float32)
    venv.step(a)
    failing.append(venv.envs[1].session._buffers(venv.envs[1].ticks_per_decision).initial)
    _, reward, terminated, _, info = venv.step(a)
    assert list(terminated) == [False, True, False]
    assert info["termination_reason"][1] == reason and list(info["failed"]) == [False, True, False]
    assert venv.envs[0].session.time == venv.envs[2].session.time == pytest.approx(0.2)
    single = gym.make("RehabCircle-v1", **KW)
    single.reset(seed=1)  # the batch's second environment
    single.step(a[0])
    env = single.unwrapped
    failing[0] = env.session._buffers(env.ticks_per_decision).initial
    _, r, ended, _, one = single.step(a[0])
    assert ended and one["termination_reason"] == reason and r == reward[1]
    venv.close()


def test_a_copy_continues_as_the_original_would() -> None:
    venv = RehabCircleVectorEnv(2, env_class=RehabCircleEnv, threads=2, **KW)
    venv.reset(seed=5)
    acts = _actions(venv.action_space, 6, seed=2)
    venv.step(acts[0])
    twin = copy.deepcopy(venv)
    for a in acts[1:]:
        x, y = venv.step(a), twin.step(a)
        assert np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2, "threads": 0}, "threads"),
        ({"num_envs": 2, "autoreset_mode": "Later"}, "autoreset_mode"),
        ({"num_envs": 2, "max_episode_steps": 0}, "max_episode_steps"),
    ],
)
def test_bad_arguments_are_refused_by_name(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        RehabCircleVectorEnv(env_class=RehabCircleV1Env, **kwargs)


# -- stable-baselines3 -------------------------------------------------------------------
def test_the_sb3_adapter_gives_dummy_vec_envs_transitions() -> None:
    """BatchedVecEnv against SB3's DummyVecEnv of Monitor-wrapped single envs:
    observations, rewards, dones, terminal observations, the time-limit flag and
    Monitor's episode records, through resets, with SB3's seeding."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rehab_gym.agents.vec_env import BatchedVecEnv

    batched = BatchedVecEnv.make(RehabCircleEnv, 3, threads=2, **KW)
    dummy = DummyVecEnv([lambda: Monitor(RehabCircleEnv(**KW)) for _ in range(3)])
    assert batched.env_is_wrapped(Monitor) == dummy.env_is_wrapped(Monitor) == [True] * 3
    batched.seed(7)
    dummy.seed(7)
    assert np.array_equal(batched.reset(), dummy.reset())
    terminal = 0
    for a in _actions(gym.spaces.Box(-1, 1, (3, 4)), 12):
        batched.step_async(a)
        dummy.step_async(a)
        x, y = batched.step_wait(), dummy.step_wait()
        for p, q in zip(x[:3], y[:3], strict=True):
            assert np.array_equal(p, q) and p.dtype == q.dtype
        for i1, i2 in zip(x[3], y[3], strict=True):
            assert set(i1) == set(i2)
            assert i1["TimeLimit.truncated"] == i2["TimeLimit.truncated"]
            if "terminal_observation" in i1:
                terminal += 1
                assert i1["episode"]["r"] == i2["episode"]["r"]
                assert i1["episode"]["l"] == i2["episode"]["l"] == 5
                assert np.array_equal(i1["terminal_observation"], i2["terminal_observation"])
    assert terminal == 6
    assert batched.get_attr("patient") == [e.unwrapped.patient for e in dummy.envs]
    assert batched.env_method("_check_action", np.zeros(4), indices=[1])[0].tolist() == [0.0] * 4
    batched.set_attr("omega", 5.0, indices=[0])
    assert batched.get_attr("omega") == [5.0, 10.0, 10.0]
    batched.close()
    dummy.close()


def test_the_sb3_adapters_env_method_reset_starts_the_episode_again_as_dummy_vec_envs() -> None:
    """``env_method("reset")`` mid-episode: the episode's return and length start again,
    as ``Monitor``'s and ``TimeLimit``'s ``reset`` do under ``DummyVecEnv`` of
    ``gym.make`` environments; an attribute that is not a method is refused."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rehab_gym.agents.vec_env import BatchedVecEnv

    kw = {"patients": "default", "session_s": 1.0}
    batched = BatchedVecEnv.make(RehabCircleV1Env, 2, max_episode_steps=6, **kw)
    dummy = make_vec_env(
        "RehabCircle-v1", 2, vec_env_cls=DummyVecEnv, env_kwargs={**kw, "max_episode_steps": 6}
    )
    batched.seed(5)
    dummy.seed(5)
    assert np.array_equal(batched.reset(), dummy.reset())
    episodes = []
    for k, a in enumerate(_actions(gym.spaces.Box(-1, 1, (2, 3)), 12, seed=2)):
        if k == 3:
            ours = batched.env_method("reset", seed=9, indices=[0])
            theirs = dummy.env_method("reset", seed=9, indices=[0])
            assert np.array_equal(ours[0][0], theirs[0][0])
        batched.step_async(a)
        dummy.step_async(a)
        x, y = batched.step_wait(), dummy.step_wait()
        for p, q in zip(x[:3], y[:3], strict=True):
            assert np.array_equal(p, q)
        for i1, i2 in zip(x[3], y[3], strict=True):
            assert i1["TimeLimit.truncated"] == i2["TimeLimit.truncated"]
            if "episode" in i2:
                assert i1["episode"]["r"] == i2["episode"]["r"]
                assert i1["episode"]["l"] == i2["episode"]["l"]
                episodes.append(i1["episode"]["l"])
    assert sorted(episodes) == [6, 6, 6]  # env 0's second episode: steps 3 to 8
    with pytest.raises(TypeError, match="'omega' is not a method"):
        batched.env_method("omega")
    batched.close()
    dummy.close()


def test_the_sb3_adapter_refuses_another_object() -> None:
    from rehab_gym.agents.vec_env import BatchedVecEnv

    with pytest.raises(TypeError, match="RehabCircleVectorEnv"):
        BatchedVecEnv(RehabCircleV1Env(patients="default"))  # type: ignore[arg-type]


def test_training_on_the_batched_env_learns_exactly_what_dummy_vec_env_learns(tmp_path) -> None:
    """`rehab-gym train`'s default (batched) and DummyVecEnv: the same PPO weights after
    two updates, and the same evaluations (both evaluate on a Monitor-wrapped env)."""
    import torch
    from stable_baselines3 import PPO

    from rehab_gym.agents.config import TrainConfig
    from rehab_gym.agents.train import train

    weights, evals = {}, {}
    for kind in ("batched", "dummy"):
        cfg = TrainConfig(
            name="t", algo="ppo", total_timesteps=256, n_envs=2, vec_env=kind, eval_freq=128,
            checkpoint_freq=10_000, env={"session_s": 3.0},
            hyperparameters={"n_steps": 64, "batch_size": 64, "n_epochs": 2},
        )  # fmt: skip
        train(cfg, tmp_path / kind, progress_bar=False)
        model = PPO.load(str(tmp_path / kind / "model.zip"), device="cpu")
        weights[kind] = torch.cat([p.flatten() for p in model.policy.parameters()]).detach()
        evals[kind] = np.load(tmp_path / kind / "eval" / "evaluations.npz")["results"]
    assert torch.equal(weights["batched"], weights["dummy"])
    assert np.array_equal(evals["batched"], evals["dummy"])


def test_a_batch_of_environments_built_already_steps_each_as_itself() -> None:
    """``of_envs`` batches environments of different settings (one patient each), and
    every one steps as it does alone; what cannot be a batch is refused by name."""
    pids = ("validation-000", "validation-003", "validation-005")
    batch = RehabCircleVectorEnv.of_envs(
        [RehabCircleV1Env(patients=p, session_s=0.5) for p in pids], threads=2
    )
    singles = [RehabCircleV1Env(patients=p, session_s=0.5) for p in pids]
    assert batch.num_envs == 3 and batch.threads == 2
    obs, info = batch.reset(seed=4)
    assert list(info["patient"]) == list(pids)
    for i, env in enumerate(singles):
        assert np.array_equal(obs[i], env.reset(seed=4 + i)[0])
    for a in _actions(batch.action_space, 3):
        got = batch.step_each(a)
        for (o, r, *_), env, row in zip(got, singles, a, strict=True):
            o_ref, r_ref, *_ = env.step(row)
            assert np.array_equal(o, o_ref) and r == r_ref
    batch.close()
    with pytest.raises(ValueError, match="at least one"):
        RehabCircleVectorEnv.of_envs([])
    with pytest.raises(TypeError, match="RehabCircle environments"):
        RehabCircleVectorEnv.of_envs([gym.make("Pendulum-v1")])
    with pytest.raises(ValueError, match="one class"):
        RehabCircleVectorEnv.of_envs([RehabCircleEnv(**KW), RehabCircleV1Env(**KW)])
    with pytest.raises(ValueError, match="same observation"):  # faults add a mask
        RehabCircleVectorEnv.of_envs(
            [RehabCircleV1Env(**KW), RehabCircleV1Env(**KW, faults="mild")]
        )
    env = RehabCircleV1Env(**KW)
    with pytest.raises(ValueError, match="distinct"):
        RehabCircleVectorEnv.of_envs([env, env])
    assert RehabCircleVectorEnv.of_envs([env]).threads == 1  # the default: at most the envs
    with pytest.raises(ValueError, match="threads"):
        RehabCircleVectorEnv.of_envs([RehabCircleEnv(**KW)], threads=0)
