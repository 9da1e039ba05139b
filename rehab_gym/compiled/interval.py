"""One stretch of a session, compiled: the desired path's joint motion, the patient's
prepared ticks, and the stretch's summary.

:meth:`rehab_gym.session.CoupledSession.run_interval` does with these functions what
:meth:`~rehab_gym.session.CoupledSession.run` with a log followed by
:meth:`rehab_gym.interval.IntervalSummary.from_log` does in NumPy (the reference form,
``compiled=False``; the tests compare the two):

1. :func:`interval_times` and (for the environment's
   :class:`~rehab_gym.task.circle_command.MovingCircle`) :func:`moving_circle`: the times
   at which the stretch samples its path, and the samples;
2. :func:`prepare_interval`: the device's inverse kinematics and joint velocities along
   the desired path (the servos' controls ``Kp q_d + Kd qdot_d``), and the patient's
   prepared ticks: the arm's inverse kinematics at the six times of each tick and
   central differences;
3. :func:`rehab_gym.compiled.session_loop.run_ticks`, the session's loop, which, given
   the patient's ``geometry``, also computes each tick's muscle lengths and moment arms
   at the planned posture from MuJoCo's tendon geometry (``mj_fwdPosition`` on the arm
   model) and MuJoCo's own muscle curves (``mju_muscleGain``, ``mju_muscleBias``) as it
   plans the tick, where the inverse dynamics then reuses that position stage;
4. :func:`finish_interval`: the armband's counts
   (:func:`rehab_gym.physiology.emg.armband_counts`, compiled), the paper's kernel filter
   by its exact recursion, and the sums the summary is made of (squared tracking error,
   steps outside the box, saturated steps, the peak tip force, N_EMG, the filtered
   channels, the squared activations).

:func:`plan_interval` is steps 1 and 2 in one call, and
:func:`rehab_gym.compiled.session_loop.run_interval` runs it, the loop and step 4 in one
call. The random draws (motor noise, the armband's carriers and sensor noise) are made
in Python before that call, in the reference form's order. A division by zero (a target
exactly at full stretch) gives infinities as in NumPy, not an exception.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit

from rehab_gym.compiled.cache import announce_if_uncached, drop_stale_cache
from rehab_gym.device.physics import gravity_at
from rehab_gym.physiology.emg import armband_counts

#: files (package-relative) whose functions and constants this module's cache contains
DEPENDENCIES = ("compiled/mujoco_c.py", "device/physics.py", "physiology/emg.py")
_PACKAGE = Path(__file__).resolve().parents[1]
drop_stale_cache(Path(__file__), tuple(_PACKAGE / f for f in DEPENDENCIES))
announce_if_uncached(Path(__file__))
_gravity_at = njit(gravity_at)
_armband_counts = njit(armband_counts)

#: :func:`prepare_interval`'s ``which`` when every target is reachable, when one of the
#: device's is not, and when one of the arm's is not
REACHABLE, DEVICE_OUT_OF_REACH, ARM_OUT_OF_REACH = -1, 0, 1
#: the sums :func:`finish_interval` writes, in order
SUMS = (
    "squared_error_x", "squared_error_y", "squared_error_z", "outside_steps",
    "saturated_steps", "peak_force", "n_emg", "squared_activation", "emg_samples",
)  # fmt: skip
_LARGEST = np.finfo(np.float64).max


@njit(cache=True, nogil=True)
def interval_times(t_start, dt, n_steps, period, lead, delay, fd, out):  # type: ignore[no-untyped-def]
    """The times at which an interval samples its path, into ``out``: the ``n_steps``
    physics steps' ``t_start + k dt``, then for each tick ``t_j = t_start + j period``
    (as many as rows remain, in sixes) the planned time ``t_j + lead`` and the delayed
    time ``t_j - delay``, each with its neighbours ``-+ fd`` (see
    :meth:`rehab_gym.physiology.neural.PatientController.target_times`)."""
    for k in range(n_steps):
        out[k] = t_start + dt * k
    for j in range((out.shape[0] - n_steps) // 6):
        t = t_start + period * j
        t_plan, t_past = t + lead, t - delay
        row = n_steps + 6 * j
        out[row], out[row + 1], out[row + 2] = t_plan + -fd, t_plan, t_plan + fd
        out[row + 3], out[row + 4], out[row + 5] = t_past + -fd, t_past, t_past + fd


@njit(cache=True, nogil=True)
def moving_circle(params, times, pos, vel):  # type: ignore[no-untyped-def]
    """Position and velocity rows of :class:`rehab_gym.task.circle_command.MovingCircle`
    at ``times``; ``params``: ``(c0 x, y, z, rate x, y, z, radius0, radius rate, t0, omega)``."""
    c0x, c0y, c0z, cdx, cdy, cdz, r0, rd, t0, omega = params
    for k in range(times.shape[0]):
        t = times[k]
        tau = t - t0
        r = r0 + tau * rd
        s, c = math.sin(omega * t), math.cos(omega * t)
        pos[k, 0] = c0x + tau * cdx + r * s
        pos[k, 1] = c0y + tau * cdy + r * 0.0
        pos[k, 2] = c0z + tau * cdz + r * c
        vel[k, 0] = cdx + rd * s + r * (c * omega)
        vel[k, 1] = cdy + rd * 0.0 + r * (0.0 * omega)
        vel[k, 2] = cdz + rd * c + r * (-s * omega)


@njit(cache=True, error_model="numpy", nogil=True)
def prepare_interval(  # type: ignore[no-untyped-def]
    pos, vel, n_steps, kin, kp, kd, motors, controls, q_des, qd_des, has_patient, prepare
):
    """The servos' controls of the ``n_steps`` physics steps and the patient's ticks.

    ``pos``, ``vel``: the desired path at the steps' times, then (with a patient) its
    positions at the six times of each tick
    (:meth:`rehab_gym.physiology.neural.PatientController.target_times`); ``kin``:
    ``(l1, l2, shoulder x, y, z)`` of the device; ``prepare``: from
    :meth:`~rehab_gym.physiology.neural.PatientController.interval_args` (the arm's
    geometry, the FD step, the plan's targets). Fills ``q_des``, ``qd_des``, the servos'
    columns of ``controls`` and the plan's targets (the loop fills the muscles' gains,
    passive torques and moment matrices). Returns ``(which, row)``: ``(REACHABLE, -1)``,
    or the first target out of the device's reach (elbow-up branch, as
    :meth:`rehab_gym.device.kinematics.DeviceKinematics.inverse`) or of the arm's (row
    among the patient's), before anything is filled after it.
    """
    l1, l2, sx, sy, sz = kin
    for k in range(n_steps):
        dx, h, dz = pos[k, 0] - sx, pos[k, 1] - sy, pos[k, 2] - sz
        r = math.hypot(dx, dz)
        reach2 = r * r + h * h
        reach = math.sqrt(reach2)
        if not reach <= l1 + l2 or reach < abs(l1 - l2) + 1e-9 or r < 1e-9:
            return DEVICE_OUT_OF_REACH, k
        cos_beta = (l1 * l1 + reach2 - l2 * l2) / (2.0 * l1 * max(reach, 1e-300))
        q1 = math.atan2(dx, dz)
        q2 = math.atan2(h, r) + math.acos(min(max(cos_beta, -1.0), 1.0))
        s2, c2 = math.sin(q2), math.cos(q2)
        fore_r, fore_h = r - l1 * c2, -(h - l1 * s2)  # the forearm's reach and drop
        q3 = math.atan2(fore_r, fore_h)
        # joint velocities: J(q) qd = v, solved in the turret's frame; the sines and
        # cosines of q1 and q3 are those of the angles' own atan2 arguments
        fore = math.hypot(fore_r, fore_h)
        s1, c1, s3, c3 = dx / r, dz / r, fore_r / fore, fore_h / fore
        vx, vy, vz = vel[k, 0], vel[k, 1], vel[k, 2]
        radial, lateral = s1 * vx + c1 * vz, c1 * vx - s1 * vz
        dr2, dr3 = -l1 * s2, l2 * c3
        det = dr2 * l2 * s3 - dr3 * l1 * c2
        qd = (lateral / (l1 * c2 + l2 * s3), (radial * l2 * s3 - dr3 * vy) / det,
              (dr2 * vy - l1 * c2 * radial) / det)  # fmt: skip
        q = (q1, q2, q3)
        for i in range(3):
            q_des[k, i] = q[i]
            qd_des[k, i] = qd[i]
            controls[k, motors[i]] = kp[i] * q[i] + kd[i] * qd[i]
    if not has_patient:
        return REACHABLE, -1
    arm, fd, targets = prepare
    ax, ay, az, upper, lower = arm
    q = np.empty((6, 3))
    for j in range(targets.shape[0]):
        for c in range(6):  # ArmKinematics.inverse at the tick's six times
            row = n_steps + 6 * j + c
            dx, dy, dz = pos[row, 0] - ax, pos[row, 1] - ay, pos[row, 2] - az
            f, v = math.hypot(dx, dz), -dy
            cos_e = (f * f + v * v - upper * upper - lower * lower) / (2 * upper * lower)
            if not -1.0 < cos_e < 1.0:
                return ARM_OUT_OF_REACH, 6 * j + c
            e = math.acos(cos_e)
            q[c, 0] = math.atan2(-dx, -dz)
            q[c, 1] = math.atan2(f, v) - math.atan2(
                lower * math.sin(e), upper + lower * math.cos(e)
            )
            q[c, 2] = e
        for i in range(3):
            targets[j, 0, i] = q[1, i]
            targets[j, 1, i] = (q[2, i] - q[0, i]) / (2 * fd)
            targets[j, 2, i] = (q[2, i] - 2 * q[1, i] + q[0, i]) / (fd * fd)
            targets[j, 3, i] = q[4, i]
            targets[j, 4, i] = (q[5, i] - q[3, i]) / (2 * fd)
    return REACHABLE, -1


@njit(cache=True, error_model="numpy", nogil=True)
def plan_interval(  # type: ignore[no-untyped-def]
    t_start, dt, n_steps, timing, circle, times, pos, vel, kin, kp, kd, motors, controls,
    q_des, qd_des, has_patient, prepare,
):  # fmt: skip
    """:func:`interval_times`, :func:`moving_circle` and :func:`prepare_interval` in one
    call, for a :class:`~rehab_gym.task.circle_command.MovingCircle` path (``circle``:
    its parameters); ``timing``: :func:`interval_times`' ``(period, lead, delay, fd)``.
    Returns :func:`prepare_interval`'s ``(which, row)``."""
    period, lead, delay, fd = timing
    interval_times(t_start, dt, n_steps, period, lead, delay, fd, times)
    moving_circle(circle, times, pos, vel)
    return prepare_interval(
        pos, vel, n_steps, kin, kp, kd, motors, controls, q_des, qd_des, has_patient, prepare
    )


@njit(cache=True, error_model="numpy")
def _tip_force_norm(l1, l2, q1, q2, q3, tau):  # type: ignore[no-untyped-def]
    """``|J(q)^-T tau|`` (paper eq. 26), with NumPy's ``nan_to_num`` of the force."""
    s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
    s3, c3 = math.sin(q3), math.cos(q3)
    dr2, dr3 = -l1 * s2, l2 * c3
    det = dr2 * l2 * s3 - dr3 * l1 * c2
    lateral = tau[0] / (l1 * c2 + l2 * s3)
    radial = (tau[1] * l2 * s3 - l1 * c2 * tau[2]) / det
    fy = (dr2 * tau[2] - dr3 * tau[1]) / det
    force = (s1 * radial + c1 * lateral, fy, c1 * radial - s1 * lateral)
    total = 0.0
    for f in force:
        if math.isnan(f):
            f = 0.0
        elif math.isinf(f):
            f = _LARGEST if f > 0 else -_LARGEST
        total += f * f
    return math.sqrt(total)


@njit(cache=True, error_model="numpy", nogil=True)
def finish_interval(  # type: ignore[no-untyped-def]
    states, sensors, initial, desired, controls, device, pdg, box, emg, sums, emg_sum,
    tip_velocity,
):  # fmt: skip
    """The stretch's :data:`SUMS` and the filtered channels' sum, from every step's state
    and sensors (``states``, ``sensors``; ``initial``: the state before the first step).

    ``device``: the device's qpos and qvel columns in a state row, the tip's and the
    motors' columns in a sensor row, ``(l1, l2)``, the gravity parameters, and MuJoCo's
    ``qpos``, ``qvel`` with the device's addresses in them (for ``tip_velocity``, the
    tip's velocity ``J(q) qdot`` at the end, as
    :attr:`rehab_gym.device.physics.DevicePhysics.tip_velocity`); ``controls``: the
    servos' controls the loop gave them (corrected for the encoders' read-outs); ``pdg``:
    ``(Kp, Kd, torque limits, the motors' ids)``; ``box``: ``(lo, hi)``; ``emg``:
    ``(has_patient, steps per tick, the muscles' activation columns, carriers, sensor
    noise, channel gains (per tick with faults), W transposed, offsets, the kernel's
    (b1, a1, a2), the filter's state, the sensor faults' stuck counts (ticks, 8; 0: not
    stuck) and packets received (ticks,), both empty without faults)``; the filter's
    state is advanced, and a tick whose packet was lost is skipped (``sums``'
    ``emg_samples`` counts the others). Per step: the tip's error to ``desired``,
    ``desired`` outside the box, eq. (24) beyond a motor limit, the tip force of the
    applied torque (servo force plus ``G(q)``); per tick: the armband's counts, the
    kernel filter, N_EMG (eq. 33).
    Returns whether MuJoCo's ``qpos`` and ``qvel`` are finite.
    """
    qpos_cols, qvel_cols, tip_cols, force_cols, links, gravity, qpos, qvel, qadr, dadr = device
    l1, l2 = links
    q1, q2, q3 = qpos[qadr[0]], qpos[qadr[1]], qpos[qadr[1]] + qpos[qadr[2]]
    qd1, qd2, qd3 = qvel[dadr[0]], qvel[dadr[1]], qvel[dadr[1]] + qvel[dadr[2]]
    s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
    s3, c3 = math.sin(q3), math.cos(q3)
    reach, dr2, dr3 = l1 * c2 + l2 * s3, -l1 * s2, l2 * c3
    tip_velocity[0] = reach * c1 * qd1 + dr2 * s1 * qd2 + dr3 * s1 * qd3
    tip_velocity[1] = 0.0 * qd1 + l1 * c2 * qd2 + l2 * s3 * qd3
    tip_velocity[2] = -reach * s1 * qd1 + dr2 * c1 * qd2 + dr3 * c1 * qd3
    finite = True
    for v in qpos:
        finite = finite and math.isfinite(v)
    for v in qvel:
        finite = finite and math.isfinite(v)
    kp, kd, limits, motors = pdg
    lo, hi = box
    has_patient, steps_per_tick, act_cols, carrier, noise, gain, mixing_t, offset, kernel, z = emg[
        :10
    ]
    stuck, received = emg[10], emg[11]  # sensor faults (rehab_gym.faults); empty: none
    sums[:] = 0.0
    emg_sum[:] = 0.0
    tau = np.empty(3)
    for s in range(states.shape[0]):
        pre = initial if s == 0 else states[s - 1]
        q = (pre[qpos_cols[0]], pre[qpos_cols[1]], pre[qpos_cols[1]] + pre[qpos_cols[2]])
        qd = (pre[qvel_cols[0]], pre[qvel_cols[1]], pre[qvel_cols[1]] + pre[qvel_cols[2]])
        g2, g3 = _gravity_at(gravity, q[1], q[2])
        g = (0.0, g2, g3)
        saturated = False
        outside = False
        for i in range(3):
            # eq. (24) of the read-outs: the servo's control less its bias at the exact state
            cmd = controls[s, motors[i]] - kp[i] * q[i] - kd[i] * qd[i] + g[i]
            saturated = saturated or abs(cmd) > limits[i]
            tau[i] = sensors[s, force_cols[i]] + g[i]
            err = sensors[s, tip_cols[i]] - desired[s, i]
            sums[i] += err * err
            outside = outside or desired[s, i] < lo[i] - 1e-12 or desired[s, i] > hi[i] + 1e-12
        if outside:
            sums[3] += 1.0
        if saturated:
            sums[4] += 1.0
        sums[5] = max(sums[5], _tip_force_norm(l1, l2, q[0], q[1], q[2], tau))
    if not has_patient:
        return finite
    n_ticks = carrier.shape[0]
    act = np.empty((n_ticks, act_cols.shape[0]))
    for j in range(n_ticks):
        for m in range(act_cols.shape[0]):
            act[j, m] = states[(j + 1) * steps_per_tick - 1, act_cols[m]]
            sums[7] += act[j, m] * act[j, m]
    raw = _armband_counts(act, carrier, noise, gain, mixing_t, offset)
    b1, a1, a2 = kernel
    faults = received.shape[0] > 0
    for j in range(n_ticks):  # scipy's lfilter (transposed direct form II), b0 = b2 = 0
        if faults and not received[j]:
            continue  # a lost packet: the filter skips it, its state held
        square = 0.0
        for c in range(raw.shape[1]):
            y = z[0, c]
            x = abs(float(raw[j, c]))
            if faults and stuck[j, c] != 0.0:
                x = abs(stuck[j, c])
            z[0, c] = z[1, c] + x * b1 - y * a1
            z[1, c] = -(y * a2)
            emg_sum[c] += y
            square += y * y
        sums[6] += math.sqrt(square)
        sums[8] += 1.0
    return finite
