"""The paper's assessment: the vertical spiral with a patient, recorded to a file.

The device guides the patient's hand round the exploratory vertical spiral (eq. 32, 56
s) with the Table 1 vertical-spiral gains while the armband records; the result is a
:class:`~rehab_gym.recording.Recording` in the format a real session would also have (the
tip position is what the device reports: the forward kinematics of its encoders' read-out).

With ``faults`` (:mod:`rehab_gym.faults`; off by default) the sensors fail as in the
environment, drawn from a stream of their own so the session is otherwise the same one:
lost EMG packets are rows the recording does not have (gaps in ``emg_time_s``), a lifted
electrode's channel reads with its gain lowered and its noise raised, a saturated one
reads its rail (+-127 counts), and a tip dropout is device samples the recording does not
have (gaps in ``device_time_s``). The recording's metadata count them under ``faults``
(the simulator's ground truth: a real recording does not know its own faults).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rehab_gym import __version__, paper
from rehab_gym.faults import SensorFaults
from rehab_gym.physiology.muscles import effort_truth
from rehab_gym.physiology.patient import Patient
from rehab_gym.recording import Recording
from rehab_gym.session import STEPS_PER_TICK, CoupledSession, SessionLog
from rehab_gym.trajectories import Trajectory, VerticalSpiral


def run_assessment(
    patient: Patient,
    seed: int = 0,
    trajectory: Trajectory | None = None,
    duration: float | None = None,
    faults: Any = None,
) -> Recording:
    """Simulate the assessment and return its recording (tip at 1 kHz, EMG at 200 Hz).

    ``faults``: ``None``/``"off"``, a preset's name or a
    :class:`~rehab_gym.faults.SensorFaults` (see the module docstring).
    """
    trajectory = trajectory or VerticalSpiral()
    duration = trajectory.duration if duration is None else float(duration)
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration}")
    sensor_faults = SensorFaults.coerce(faults)
    gains = paper.gains_for(trajectory.name, fallback="vertical_spiral")
    rng = np.random.default_rng(seed)
    session = CoupledSession(patient, rng, gains=gains)
    n_ticks = round(duration / session.tick)
    n_steps = n_ticks * STEPS_PER_TICK
    emg_faults, tip_ok = None, np.ones(n_steps, np.bool_)
    if sensor_faults is not None:  # a stream of its own: the other draws stay the same
        # tip readings per device sample: the plan's "decisions" are the device's samples
        plan = sensor_faults.plan(rng.spawn(1)[0], duration, session.tick, session.dt)
        emg_faults = plan.interval(0, n_ticks)
        tip_ok[: plan.tip_ok.size] = plan.tip_ok[:n_steps]
    log = SessionLog()
    session.run(trajectory, n_ticks, log, emg_faults)
    a = log.arrays()
    got = a["emg_received"]
    if got.sum() < 2 or tip_ok.sum() < 2:
        raise ValueError(
            f"the sensor faults left {int(got.sum())} EMG and {int(tip_ok.sum())} device "
            "samples of the assessment; a recording needs at least 2 of each"
        )
    metadata: dict[str, Any] = {
        "source": "simulated",
        "patient_id": patient.patient_id,
        "patient_fingerprint": patient.fingerprint,
        "device": "DH-GT (rehab_gym MuJoCo model)",
        "trajectory": trajectory.name,
        "seed": seed,
        "duration_s": duration,
        "software_version": __version__,
        "effort_truth_mean": effort_truth(a["activation"]),
        # the armband's expected rectified amplitude at maximal voluntary contraction,
        # per channel (counts): what an MVC trial measures, for normalising the EMG
        "emg_mvc_counts": [float(v) for v in session.armband.mvc_amplitude()],  # type: ignore[union-attr]
    }
    if emg_faults is not None:
        assert sensor_faults is not None
        metadata["faults"] = {
            "settings": sensor_faults.to_dict(),
            "lost_emg_samples": int((~got).sum()),
            "lifted_channel_samples": int((emg_faults.gain_scale != 1.0).sum()),
            "saturated_channel_samples": int((emg_faults.stuck != 0.0).sum()),
            "lost_device_samples": int((~tip_ok).sum()),
        }
    return Recording(
        device_time_s=a["time"][tip_ok],
        # what the device reports: the forward kinematics of the encoders' read-out
        tip_position_m=a["tip_readout"][tip_ok],
        device_rate_hz=1.0 / session.dt,
        emg_time_s=a["tick_time"][got],
        emg_raw=a["emg_raw"][got],
        metadata=metadata,
    )
