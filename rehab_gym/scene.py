"""The MuJoCo scene: the device and, optionally, a patient's arm holding its stylus.

:func:`build_scene` compiles one ``MjModel`` from the device's MJCF and the patient's
arm (:mod:`rehab_gym.physiology.arm`), coupling the hand's grip site to the stylus tip
with a ``connect`` equality (a ball joint whose softness models the grip's compliance).
:class:`SceneIndex` resolves every name the simulation needs once, so nothing else uses
magic indices.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from rehab_gym import paper
from rehab_gym.device.physics import JOINTS as DEVICE_JOINTS
from rehab_gym.device.physics import MOTORS, device_xml_path
from rehab_gym.physiology.arm import ArmKinematics, add_arm
from rehab_gym.physiology.muscles import ARM_JOINTS, MUSCLE_NAMES
from rehab_gym.physiology.patient import Patient

#: grip coupling: MuJoCo solref (time constant s, damping ratio) of the connect equality
GRIP_SOLREF = (0.01, 1.0)


def build_scene(
    patient: Patient | None = None, pd_gains: paper.PDGains | None = None
) -> mujoco.MjModel:
    """Compile the device alone (``patient=None``) or with ``patient``'s arm attached.

    Without ``pd_gains`` the device's actuators are plain torque motors (``ctrl`` = motor
    torque, clamped by ``ctrlrange``). With ``pd_gains`` they become the paper's PD+G
    controller (eq. 24) in MuJoCo's own terms (see :func:`make_pdg_servos`).
    """
    spec = mujoco.MjSpec.from_file(str(device_xml_path()))
    if pd_gains is not None:
        make_pdg_servos(spec, pd_gains)
    if patient is not None:
        add_arm(spec, patient)
        eq = spec.add_equality(
            name="grip",
            type=mujoco.mjtEq.mjEQ_CONNECT,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            name1="hand_grip",
            name2="tip",
        )
        eq.solref = list(GRIP_SOLREF)
    return _without_idle_collisions(spec.compile())


def _without_idle_collisions(model: mujoco.MjModel) -> mujoco.MjModel:
    """``model``, with MuJoCo's collision detection off when nothing in it can touch:
    no geom has a contact type or affinity and no contact pair is declared. Detection
    would find no contact, and the same state comes of every step (it costs about 8 % of
    the coupled scene's ``mj_step``); a scene extended with a geom that can collide
    keeps it."""
    if not np.any(model.geom_contype | model.geom_conaffinity) and model.npair == 0:
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return model


def make_pdg_servos(spec: mujoco.MjSpec, gains: paper.PDGains) -> None:
    """Turn the device's torque motors into eq. (24)'s PD+G servos, in MuJoCo's terms.

    Each motor becomes a ``general`` actuator with unit gain and affine bias
    ``-Kp L - Kd dL/dt``, where the actuator length ``L`` is the device coordinate
    (``q1``, ``q2``, and the tendon ``q3``). With the control
    ``u = Kp q_d + Kd qdot_d`` its force is exactly
    ``-Kp (q - q_d) - Kd (qdot - qdot_d)``, evaluated by MuJoCo at every step.
    ``G(q)`` is MuJoCo's gravity compensation of the device's bodies (``gravcomp=1``):
    the exact gravity torque of the model at every step.

    The servo's bias uses the exact joint state; the real controller sees only the
    encoders' read-outs (quantised angles and a velocity estimated from them). The session
    therefore adds, at every physics step, ``Kp (q - p) + Kd (qdot - v)`` to ``u``
    (:func:`rehab_gym.device.readout.servo_correction`, from the state the step starts
    at), so the servo applies eq. (24) of the read-outs ``p`` and ``v``. ``G`` stays the
    exact state's: the count's effect on it is below 1e-5 N m.

    The motor limit applies to the whole eq. (24) torque: the PD part is clamped by the
    actuator's ``forcerange``, which the session shifts by ``-G(q)`` every
    :data:`rehab_gym.session.LIMIT_UPDATE_TICKS` ticks (at the state predicted half-way
    to the next shift), so ``|PD + G| <= limit`` holds up to the change of ``G`` in that
    time. Force sensors named ``<motor>_force`` read the PD part back. Call it before the
    arm is added: only the device's bodies are gravity-compensated.

    The scene integrates with MuJoCo's semi-implicit Euler, which keeps the joints'
    damping implicit but evaluates actuator forces at the start of each step: the servo
    torque is computed from the measured state and held for the 1 ms step, as the
    device's 1 kHz digital servo loop does. (``implicitfast`` would also treat the servos'
    ``-Kd dL/dt`` term implicitly, i.e. damp with the end-of-step velocity.)
    """
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    for body in spec.worldbody.find_all(mujoco.mjtObj.mjOBJ_BODY):
        body.gravcomp = 1.0
    for name, kp, kd in zip(MOTORS, gains.kp, gains.kd, strict=True):
        act = spec.actuator(name)
        limit = float(act.ctrlrange[1])
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm = [1.0] + [0.0] * 9
        act.biasprm = [0.0, -float(kp), -float(kd)] + [0.0] * 7
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-limit, limit]
        spec.add_sensor(
            name=f"{name}_force",
            type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
            objtype=mujoco.mjtObj.mjOBJ_ACTUATOR,
            objname=name,
        )


#: effective mass (kg) of the stylus the patient has learnt to carry (the device's
#: moving links plus reflected rotor inertia, roughly), added to the patient's internal model
TOOL_MASS_KG = 0.09


def build_arm_model(patient: Patient) -> mujoco.MjModel:
    """The patient's arm alone, without muscles, holding a point mass for the stylus.

    It is the patient controller's internal model for inverse dynamics: people learn a
    tool's inertia, so the handle's effective mass (:data:`TOOL_MASS_KG`) is included,
    weightless because the device's PD+G compensates its own gravity.
    """
    spec = mujoco.MjSpec.from_file(str(device_xml_path()))
    # keep the option block (timestep, gravity along -y) but not the device's bodies
    for body in list(spec.worldbody.bodies):
        spec.delete(body)
    for obj in list(spec.actuators) + list(spec.tendons) + list(spec.sensors):
        spec.delete(obj)
    add_arm(spec, patient, muscles=False)
    fore = spec.body("forearm_h")
    grip = spec.site("hand_grip")
    tool = fore.add_body(name="tool", pos=list(grip.pos))
    tool.mass = TOOL_MASS_KG
    tool.inertia = [1e-6, 1e-6, 1e-6]
    tool.explicitinertial = True
    tool.gravcomp = 1.0  # the device compensates its own weight: the tool has inertia only
    return _without_idle_collisions(spec.compile())


@dataclass(frozen=True)
class SceneIndex:
    """Addresses of the scene's named elements."""

    device_qpos: NDArray[np.int64]
    device_dof: NDArray[np.int64]
    motors: NDArray[np.int64]
    arm_qpos: NDArray[np.int64]
    arm_dof: NDArray[np.int64]
    muscles: NDArray[np.int64]
    muscle_act: NDArray[np.int64]
    tip_site: int
    grip_site: int

    @classmethod
    def of(cls, model: mujoco.MjModel) -> SceneIndex:
        has_arm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, ARM_JOINTS[0]) >= 0
        arm_joints = ARM_JOINTS if has_arm else ()
        names = MUSCLE_NAMES if has_arm else ()
        muscles = np.array([model.actuator(m).id for m in names], dtype=np.int64)
        return cls(
            device_qpos=np.array([model.joint(j).qposadr[0] for j in DEVICE_JOINTS]),
            device_dof=np.array([model.joint(j).dofadr[0] for j in DEVICE_JOINTS]),
            motors=np.array([model.actuator(a).id for a in MOTORS]),
            arm_qpos=np.array([model.joint(j).qposadr[0] for j in arm_joints], dtype=np.int64),
            arm_dof=np.array([model.joint(j).dofadr[0] for j in arm_joints], dtype=np.int64),
            muscles=muscles,
            muscle_act=model.actuator_actadr[muscles].astype(np.int64),
            tip_site=model.site("tip").id,
            grip_site=model.site("hand_grip").id if has_arm else -1,
        )

    @property
    def has_patient(self) -> bool:
        return self.muscles.size > 0


def place_arm_at_tip(
    model: mujoco.MjModel, data: mujoco.MjData, patient: Patient, index: SceneIndex
) -> None:
    """Set the arm's joints so the grip is at the stylus tip (call after the device is set)."""
    mujoco.mj_kinematics(model, data)
    q_arm = ArmKinematics.for_patient(patient).inverse(data.site_xpos[index.tip_site])
    data.qpos[index.arm_qpos] = q_arm
    mujoco.mj_forward(model, data)
