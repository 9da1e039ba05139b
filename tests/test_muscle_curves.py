"""The vectorised muscle curves are MuJoCo's own (mju_muscleGain / mju_muscleBias)."""

from __future__ import annotations

import mujoco
import numpy as np

from rehab_gym.physiology.muscles import MuscleCurves
from rehab_gym.physiology.patient import get_patient
from rehab_gym.scene import SceneIndex, build_scene


def test_equal_to_mujoco_over_and_beyond_the_operating_range(rng) -> None:
    for pid in ("default", "test-003"):
        model = build_scene(get_patient(pid))
        muscles = SceneIndex.of(model).muscles
        curves = MuscleCurves(model, muscles)
        n = 3000
        lr = model.actuator_lengthrange[muscles]
        span = lr[:, 1] - lr[:, 0]
        length = lr[:, 0] + span * rng.uniform(-0.3, 1.3, (n, len(muscles)))
        velocity = rng.uniform(-3.0, 3.0, (n, len(muscles)))
        gain, bias = curves.gain(length, velocity), curves.bias(length)
        for i in range(0, n, 7):
            for k, a in enumerate(muscles):
                g = mujoco.mju_muscleGain(
                    length[i, k], velocity[i, k], lr[k], model.actuator_acc0[a],
                    model.actuator_gainprm[a, :9],
                )  # fmt: skip
                b = mujoco.mju_muscleBias(
                    length[i, k], lr[k], model.actuator_acc0[a], model.actuator_biasprm[a, :9]
                )
                assert abs(gain[i, k] - g) <= 1e-9 * (1.0 + abs(g))
                assert abs(bias[i, k] - b) <= 1e-9 * (1.0 + abs(b))
        # every piece of the curves was visited
        assert np.any(gain == 0.0) and np.any(gain < 0.0)
        assert np.any(bias == 0.0) and np.any(bias < 0.0)
