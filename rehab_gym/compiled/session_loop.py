"""The session's blocks of ticks, compiled: patient controller, servo limits, ``mj_step``.

:func:`run_ticks` does, in one call, what :meth:`rehab_gym.session.CoupledSession.run`
does block by block in its reference form (``compiled=False``): for every block of up
to ``delay + 1`` ticks the patient plans its excitations from the states already
measured (delayed PD feedback on the target, the arm's inverse dynamics by MuJoCo's
``mj_inverse``, minimum squared activation, motor noise, the excitation that reaches
the activation in one tick, with the patient's own prediction of its activation within
the block); then every physics step sets the controls and calls ``mj_step``, and the
servos' torque limits are shifted by the gravity torque every
:data:`rehab_gym.session.LIMIT_UPDATE_TICKS` ticks. The state and the sensors after
every step are written out as :mod:`mujoco.rollout` would return them. The tests check
that both forms give the same session.

:func:`run_interval` is an environment's decision interval in one call: the path planned
(:mod:`rehab_gym.compiled.interval`), :func:`run_ticks`, and the summary's sums, so that
the whole interval runs without Python's GIL.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from numba import njit

from rehab_gym.compiled.cache import announce_if_uncached, drop_stale_cache
from rehab_gym.compiled.interval import REACHABLE, finish_interval, plan_interval
from rehab_gym.compiled.mujoco_c import (
    mj_fwd_position,
    mj_get_state,
    mj_inverse,
    mj_inverse_skip,
    mj_step,
    mju_muscle_bias,
    mju_muscle_gain,
)
from rehab_gym.compiled.static_optimization import min_activation
from rehab_gym.device.physics import gravity_at
from rehab_gym.device.readout import servo_correction
from rehab_gym.physiology.neural import excitation_step

#: files (package-relative) whose functions and constants this module's cached machine code
#: contains; numba notices a change of this file only
DEPENDENCIES = (
    "compiled/interval.py", "compiled/mujoco_c.py", "compiled/static_optimization.py",
    "device/physics.py", "device/readout.py", "physiology/emg.py", "physiology/neural.py",
    "physiology/muscles.py",
)  # fmt: skip


_PACKAGE = Path(__file__).resolve().parents[1]
drop_stale_cache(Path(__file__), tuple(_PACKAGE / f for f in DEPENDENCIES))
announce_if_uncached(Path(__file__))
# not cached on their own (their own caches would not notice a change of a constant they
# use from another file): they are compiled into run_ticks, whose cache the check covers
_gravity_at = njit(gravity_at)
_excitation_step = njit(excitation_step)
_servo_correction = njit(servo_correction)

#: returned by :func:`run_ticks` when every step ran
COMPLETED = -1
#: MuJoCo's position stage (``mjSTAGE_POS``): the inverse dynamics of a tick whose
#: tendon geometry was just computed at the same posture skips it
_POSITION_STAGE = int(mujoco.mjtStage.mjSTAGE_POS)


@njit(cache=True)
def _append(delay_line, q, qd):  # type: ignore[no-untyped-def]
    """Append one arm state to the delay line ``(q rows, qd rows, [count])``, oldest first,
    at most its length."""
    hist_q, hist_qd, count = delay_line
    n = count[0]
    size = hist_q.shape[0]
    if n == size:
        for i in range(size - 1):
            hist_q[i] = hist_q[i + 1]
            hist_qd[i] = hist_qd[i + 1]
        n -= 1
    hist_q[n] = q
    hist_qd[n] = qd
    count[0] = n + 1


@njit(cache=True)
def _muscle_geometry(j, targets, geometry, gains, bias_torque, moments):  # type: ignore[no-untyped-def]
    """Tick ``j``'s muscle gains, passive torque and moment matrix ``dL/dq`` at its
    planned posture ``targets[j, 0]`` (velocity ``targets[j, 1]``), from the tendons'
    lengths and Jacobian that ``mj_fwdPosition`` on the arm model has just computed
    there, and MuJoCo's muscle curves; ``geometry``: the arm data's tendon arrays, the
    Jacobian's sparse layout and MuJoCo's muscle parameters."""
    _, ten_length, ten_j, rownnz, rowadr, colind, lengthrange, acc0, gainprm, biasprm = geometry
    for i in range(3):
        bias_torque[j, i] = 0.0
    for m in range(gains.shape[1]):
        for i in range(3):
            moments[j, m, i] = 0.0
        for k in range(rowadr[m], rowadr[m] + rownnz[m]):
            moments[j, m, colind[k]] = ten_j[k]
        length, velocity = ten_length[m], 0.0
        for i in range(3):
            velocity += moments[j, m, i] * targets[j, 1, i]
        lr, a0 = lengthrange[m].ctypes.data, acc0[m]
        gains[j, m] = mju_muscle_gain(length, velocity, lr, a0, gainprm[m].ctypes.data)
        passive = mju_muscle_bias(length, lr, a0, biasprm[m].ctypes.data)
        for i in range(3):
            bias_torque[j, i] += passive * moments[j, m, i]


@njit(cache=True)
def _plan(j0, k, plan, delay_line, geometry, act_now, exc):  # type: ignore[no-untyped-def]
    """Excitations ``exc[:k]`` for the ``k`` ticks from prepared tick ``j0``.

    With ``geometry`` (its first entry True: the session's compiled interval) each
    tick's muscle gains, passive torque and moment matrix are computed here, at the
    tick's planned posture (:func:`_muscle_geometry`), and the inverse dynamics at that
    posture skips the position stage ``mj_fwdPosition`` has just computed; without it
    they were prepared already and ``mj_inverse`` runs whole.

    ``plan`` is the first part of
    :meth:`rehab_gym.physiology.neural.PatientController.compiled_args`: the arm model's
    and data's addresses and views, ``targets`` (ticks, 5, 3: target position, velocity,
    acceleration at the planned time, position and velocity at the delayed time), the
    muscles' gains and passive torque, their moment matrices ``dL/dq`` (ticks, 8, 3) at the
    planned postures, the activation floor,
    ``(omega, damping ratio, motor noise, period, mu, tol, max_iter)``, the motor noise,
    and the arrays it updates (multipliers, last torque, last activation target).
    """
    (
        arm_m, arm_d, arm_qpos, arm_qvel, arm_qacc, arm_qfrc, targets, gains, bias_torque,
        moments, lower, params, noise, multipliers, last_torque, last_target,
    ) = plan  # fmt: skip
    omega, zeta, motor_noise, period, mu, tol, max_iter = params
    hist_q, hist_qd, count = delay_line
    delay = hist_q.shape[0] - 1
    newest = count[0] - 1
    n_m = moments.shape[1]
    a_mat = np.empty((3, n_m))
    residual = np.empty(3)
    a_star = np.empty((k, n_m))
    sol = np.empty(n_m)
    warm0 = multipliers.copy()
    warm = np.empty(3)
    last_converged = False
    with_geometry = geometry[0]
    for j in range(k):
        row = max(0, newest - delay + j)
        tgt = targets[j0 + j]
        if with_geometry:
            for i in range(3):
                arm_qpos[i] = tgt[0, i]
            mj_fwd_position(arm_m, arm_d)
            _muscle_geometry(j0 + j, targets, geometry, gains, bias_torque, moments)
        for i in range(3):
            arm_qpos[i] = tgt[0, i]
            arm_qvel[i] = tgt[1, i]
            arm_qacc[i] = (
                tgt[2, i]
                + omega * omega * (tgt[3, i] - hist_q[row, i])
                + 2.0 * zeta * omega * (tgt[4, i] - hist_qd[row, i])
            )
        if with_geometry:
            mj_inverse_skip(arm_m, arm_d, _POSITION_STAGE, 0)
        else:
            mj_inverse(arm_m, arm_d)
        for i in range(3):
            residual[i] = arm_qfrc[i] - bias_torque[j0 + j, i]
            last_torque[i] = arm_qfrc[i]
            for m in range(n_m):
                a_mat[i, m] = moments[j0 + j, m, i] * gains[j0 + j, m]
        warm[:] = warm0  # every tick of a block starts from the block's multipliers
        last_converged = min_activation(a_mat, residual, lower, mu, tol, int(max_iter), warm, sol)
        for m in range(n_m):
            a = sol[m] * (1.0 + motor_noise * noise[j0 + j, m])
            a_star[j, m] = min(max(a, 0.0), 1.0)
    if last_converged:
        multipliers[:] = warm
    last_target[:] = a_star[k - 1]
    # the excitation that brings the first-order activation to each target in one period;
    # within the block the activation is the patient's own prediction
    a_pred = act_now.copy()
    for j in range(k):
        for m in range(n_m):
            exc[j, m], a_pred[m] = _excitation_step(a_pred[m], a_star[j, m], period)


@njit(cache=True, nogil=True)
def run_ticks(  # type: ignore[no-untyped-def]
    model, data, ctrl, qpos, qvel, act, sensordata, forcerange, controls, states, sensors,
    state_spec, n_ticks, steps_per_tick, block_ticks, limit_ticks, dt, t_start, motors,
    limits, gravity, device_cols, servo, has_patient, plan, delay_line, geometry, arm_cols,
    muscles, muscle_act, warning_number, unstable,
):  # fmt: skip
    """Run ``n_ticks`` ticks; returns :data:`COMPLETED`, or, when MuJoCo warned of a
    diverging state or control during a step (``warning_number``: MuJoCo's live warning
    counts; ``unstable``: the warnings that count) or reset its data, the first step of
    the stretch between two shifts of the torque limits in which that happened (as the
    reference form reports it); it stops at that step.

    ``controls`` (steps, nu) holds the servos' controls; the muscles' columns are filled
    here. ``states`` and ``sensors`` (steps, ...) receive the state (``state_spec``) and
    the sensor data after every step. ``gravity``:
    :attr:`rehab_gym.device.physics.GravityModel.params`; ``device_cols``: qpos
    addresses of the shoulder and elbow joints, then their dof addresses; ``servo``: the
    device's qpos and dof addresses, the read-outs' state and the rest of
    :func:`rehab_gym.device.readout.servo_correction`'s arguments: every step adds the
    correction for the encoders' read-outs to the servos' controls (in ``controls`` too,
    which so hold what the servos were given); ``arm_cols``
    (4, 3): the arm's qpos addresses, its qpos columns in ``states``, its dof addresses
    and its qvel columns in ``states``; ``plan`` and ``delay_line``: the patient's parts,
    from :meth:`rehab_gym.physiology.neural.PatientController.compiled_args`;
    ``geometry``: how each tick's muscle gains are had (:func:`_plan`).
    """
    q2_adr, elbow_adr, q2_dof, elbow_dof = device_cols
    qadr, dadr, readout, kp, kd, quantum, servo_dt, filt = servo
    dev_q, dev_qd, corr = np.empty(3), np.empty(3), np.empty(3)
    warned = 0
    for w in unstable:
        warned += warning_number[w]
    n_m = muscles.shape[0]
    nu = controls.shape[1]
    exc = np.empty((max(block_ticks, 1), n_m))
    act_now = np.empty(n_m)
    arm_q, arm_qd = np.empty(3), np.empty(3)
    tick = 0
    while tick < n_ticks:
        k = min(block_ticks, n_ticks - tick)
        s0, s1 = tick * steps_per_tick, (tick + k) * steps_per_tick
        if has_patient:
            for i in range(3):
                arm_q[i] = qpos[arm_cols[0, i]]
                arm_qd[i] = qvel[arm_cols[2, i]]
            _append(delay_line, arm_q, arm_qd)
            for m in range(n_m):
                act_now[m] = act[muscle_act[m]]
            _plan(tick, k, plan, delay_line, geometry, act_now, exc)
            for s in range(s0, s1):
                j = (s - s0) // steps_per_tick
                for m in range(n_m):
                    controls[s, muscles[m]] = exc[j, m]
        r0 = s0
        while r0 < s1:
            r1 = min(s1, r0 + limit_ticks * steps_per_tick)
            # PD + G within the motor limit: G at the state predicted half-way through
            half = 0.5 * (r1 - r0) * dt
            q2 = qpos[q2_adr] + half * qvel[q2_dof]
            q3 = q2 + qpos[elbow_adr] + half * qvel[elbow_dof]
            g2, g3 = _gravity_at(gravity, q2, q3)
            for i, grav in ((0, 0.0), (1, g2), (2, g3)):
                forcerange[motors[i], 0] = -limits[i] - grav
                forcerange[motors[i], 1] = limits[i] - grav
            for s in range(r0, r1):
                q2, qd2 = qpos[qadr[1]], qvel[dadr[1]]
                dev_q[0], dev_q[1], dev_q[2] = qpos[qadr[0]], q2, q2 + qpos[qadr[2]]
                dev_qd[0], dev_qd[1], dev_qd[2] = qvel[dadr[0]], qd2, qd2 + qvel[dadr[2]]
                _servo_correction(readout, dev_q, dev_qd, kp, kd, quantum, servo_dt, filt, corr)
                for i in range(3):
                    controls[s, motors[i]] += corr[i]
                for a in range(nu):
                    ctrl[a] = controls[s, a]
                mj_step(model, data)
                mj_get_state(model, data, states[s].ctypes.data, state_spec)
                sensors[s] = sensordata
                now = 0
                for w in unstable:
                    now += warning_number[w]
                if now != warned or not abs(states[s, 0] - (t_start + (s + 1) * dt)) < 0.5 * dt:
                    return r0
            r0 = r1
        if has_patient:
            for j in range(1, k):  # the arm's states at the starts of the following ticks
                row = states[s0 + j * steps_per_tick - 1]
                for i in range(3):
                    arm_q[i] = row[arm_cols[1, i]]
                    arm_qd[i] = row[arm_cols[3, i]]
                _append(delay_line, arm_q, arm_qd)
        tick += k
    return COMPLETED


@njit(cache=True, nogil=True)
def run_interval(plan, initial, ticks, finish):  # type: ignore[no-untyped-def]
    """A decision interval's compiled part in one call, which holds no GIL throughout.

    ``plan``: whether the path was planned already, then
    :func:`rehab_gym.compiled.interval.plan_interval`'s arguments: if it was not, the
    path is sampled and prepared here, and a target out of reach stops the interval before
    MuJoCo's state is touched. Then MuJoCo's state before the first step into ``initial``
    (``mj_getState`` with the loop's ``state_spec``), :func:`run_ticks` with the arguments
    ``ticks``, and, if every step ran,
    :func:`rehab_gym.compiled.interval.finish_interval` with the arguments ``finish``.
    Returns ``(status, finite, which, row)``: :func:`run_ticks`' status (:data:`COMPLETED`
    also when out of reach: nothing ran), whether MuJoCo's state is finite at the end
    (``True`` when nothing was summed) and the plan's ``(which, row)``."""
    which, row = REACHABLE, -1
    if not plan[0]:
        which, row = plan_interval(*plan[1:])
        if which != REACHABLE:
            return COMPLETED, True, which, row
    mj_get_state(ticks[0], ticks[1], initial.ctypes.data, ticks[11])
    status = run_ticks(*ticks)
    if status != COMPLETED:
        return status, True, which, row
    return COMPLETED, finish_interval(*finish), which, row
