"""Arguments as users give them: custom patients, NumPy numbers, spec round trips, reset
options and the video frame rate (both versions)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

import rehab_gym  # noqa: F401  (registers the ids)
from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
from rehab_gym.physiology.patient import Patient, get_patient
from rehab_gym.task.reward import RewardWeights

CLASSES = [RehabCircleEnv, RehabCircleV1Env]
WEAK = Patient("custom", height_m=1.55, mass_kg=55, strength=(0.1,) * 8)
STRONG = Patient("custom", height_m=1.9, mass_kg=95, strength=(1.9,) * 8)


def _first_effort(env, seed: int = 0, options: dict | None = None) -> float:
    env.reset(seed=seed, options=options)
    action = np.zeros(env.action_space.shape, np.float32)
    return float(env.step(action)[4]["effort_truth"])


@pytest.mark.parametrize("env_class", CLASSES)
def test_two_patients_of_one_id_are_two_scenes(env_class) -> None:
    """A patient picked by ``reset`` options, of the same id as the env's own, plays its
    own physics: what a fresh env of it plays. The scene cache was keyed by the id, so a
    sweep of one id played the first patient's scene (0.406 for the strong patient here,
    the weak one's effort, against its own 0.0023)."""
    alone = _first_effort(env_class(patients=STRONG, session_s=0.2))
    weak = env_class(patients=WEAK, session_s=0.2)
    first = _first_effort(weak)
    assert _first_effort(weak, options={"patient": STRONG}) == alone
    assert abs(first - alone) > 10 * alone  # the two patients do differ
    assert _first_effort(weak) == first  # and the first is still itself
    # a custom patient named like a built-in one is not the built-in one
    builtin = get_patient("test-003")
    twin = Patient("test-003", height_m=builtin.height_m, strength=(1.9,) * 8)
    env = env_class(patients="test", session_s=0.2)
    assert _first_effort(env, options={"patient": twin}) == _first_effort(
        env_class(patients=twin, session_s=0.2)
    )
    assert _first_effort(env, options={"patient": twin}) != _first_effort(
        env, options={"patient": "test-003"}
    )


@pytest.mark.parametrize("env_id", ["RehabCircle-v0", "RehabCircle-v1"])
def test_a_spec_round_trip_keeps_a_patient_and_a_weights_object(env_id) -> None:
    """``EnvSpec.to_json`` writes a ``Patient`` and a ``RewardWeights`` out as mappings
    (every field); ``gym.make`` of the spec read back builds the same env. Both were
    refused (the patient as not a Patient, v1's weights for their v0 fields)."""
    weights = RewardWeights(n_emg_mvc=20.0)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", ".*RehabCircle-v0 is out of date")
        env = gym.make(env_id, session_s=0.2, patients=WEAK, reward_weights=weights)
        again = gym.make(EnvSpec.from_json(env.spec.to_json()))
    assert again.unwrapped.reward_weights == weights
    assert again.unwrapped._pool == [WEAK]
    assert _first_effort(again, seed=4) == _first_effort(env, seed=4)


def test_a_weights_mapping_still_names_only_the_versions_terms() -> None:
    """Only a mapping of every field (a ``RewardWeights`` written out) is taken whole; a
    v0 term given to v1 by itself still has no effect there and is refused."""
    with pytest.raises(ValueError, match=r"unknown term\(s\) 'range_shortfall'"):
        RehabCircleV1Env(patients="default", reward_weights={"range_shortfall": 3.0})
    with pytest.raises(ValueError, match=r"unknown term\(s\) 'n_emg'"):
        RehabCircleV1Env(patients="default", reward_weights={"n_emg": 3.0, "tracking": 1.0})


def test_a_patient_mapping_is_whole_or_an_id_alone() -> None:
    """A mapping of every field is that patient; ``patient_id`` alone is the built-in
    patient of that id. A partial one is refused: it made a patient of defaults under a
    built-in name, whose results would be credited to the real one."""
    whole = {k: v for k, v in WEAK.to_dict().items()}
    assert RehabCircleV1Env(patients=whole)._pool == [WEAK]
    assert RehabCircleV1Env(patients={"patient_id": "test-003"})._pool == [get_patient("test-003")]
    with pytest.raises(
        ValueError, match=r"this one has no co_contraction, comfort_hand_m, .*, strength$"
    ):
        RehabCircleV1Env(patients={"patient_id": "test-003", "height_m": 1.6})
    with pytest.raises(ValueError, match=r"unknown field\(s\) 'hieght_m' and no "):
        RehabCircleV1Env(patients={"patient_id": "x", "hieght_m": 1.6})


@pytest.mark.parametrize("env_class", CLASSES)
def test_numpy_numbers_are_numbers(env_class) -> None:
    """A sweep's ``np.arange`` values are taken as their Python equals are (they were
    refused as 'must be a positive number'); a NumPy bool is not a number."""
    env = env_class(
        patients="default", session_s=np.int64(1), omega=np.float32(10.0),
        max_center_speed=np.float32(0.02), reward_weights={"tracking": np.float32(0.5)},
    )  # fmt: skip
    plain = env_class(patients="default", session_s=1, omega=10.0, max_center_speed=0.02,
                      reward_weights={"tracking": 0.5})  # fmt: skip
    assert env.max_decisions == plain.max_decisions == 10
    assert env.omega == plain.omega and env.reward_weights == plain.reward_weights
    # kept as Python floats: a float32 weight computed the reward in float32
    assert type(env.reward_weights.tracking) is float and type(env.omega) is float
    with pytest.raises(ValueError, match=r"^session_s must be a positive number, got np.True_"):
        env_class(patients="default", session_s=np.True_)
    with pytest.raises(ValueError, match=r"^reward weight tracking must be a non-negative"):
        env_class(patients="default", reward_weights={"tracking": np.float32("nan")})


def test_v0s_radius_limits_are_finite_and_ordered() -> None:
    """``max_radius=inf`` was taken, and every step then failed on a NaN radius."""
    with pytest.raises(ValueError, match=r"^max_radius must be a positive number, got inf"):
        RehabCircleEnv(patients="default", max_radius=float("inf"))
    with pytest.raises(ValueError, match=r"^min_radius 0.06 exceeds max_radius 0.04"):
        RehabCircleEnv(patients="default", min_radius=0.06, max_radius=0.04)


@pytest.mark.parametrize("env_class", CLASSES)
def test_reset_options_are_checked(env_class) -> None:
    """A misspelt option drew a random patient; a set's name gave its first patient."""
    env = env_class(patients="train", session_s=0.2)
    with pytest.raises(ValueError, match=r"^unknown reset option\(s\) 'patinet'; the options"):
        env.reset(seed=0, options={"patinet": "test-003"})
    with pytest.raises(ValueError, match=r"must name one patient, got 'validation', a set of 8"):
        env.reset(seed=0, options={"patient": "validation"})
    with pytest.raises(ValueError, match=r"^options\['patient'\]: patients must be a set name"):
        env.reset(seed=0, options={"patient": 3})
    _, info = env.reset(seed=0, options={"patient": "test-003"})
    assert info["patient"] == "test-003"
    # a refused reset changes nothing: the episode goes on as if it had not been asked
    env.reset(seed=5)
    state = env.np_random.bit_generator.state
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=9, options={"patinet": "test-003"})
    assert env.np_random.bit_generator.state == state


@pytest.mark.parametrize("decision_s", [0.1, 0.5])
def test_a_video_plays_at_the_sessions_own_speed(decision_s) -> None:
    """One frame per decision: ``render_fps`` is 1 / ``decision_s`` (it was 10 at any
    decision, so a video of 0.5 s decisions played 5 times too fast)."""
    env = gym.make("RehabCircle-v1", patients="default", session_s=1.0, decision_s=decision_s)
    assert env.metadata["render_fps"] == pytest.approx(1.0 / decision_s)
    assert RehabCircleV1Env.metadata["render_fps"] == 10  # the class's stays as it was


def test_sb3s_video_recorder_gets_the_sessions_frame_rate() -> None:
    """SB3's ``VecVideoRecorder`` reads ``render_fps`` from the VecEnv: the batch's
    adapter passes its sessions' own (SB3's base class left it out, so videos took 30)."""
    from rehab_gym.agents.vec_env import BatchedVecEnv

    venv = BatchedVecEnv.make(RehabCircleV1Env, 2, patients="default", session_s=1.0,
                              decision_s=0.25)  # fmt: skip
    assert venv.metadata["render_fps"] == 4.0
    venv.close()
