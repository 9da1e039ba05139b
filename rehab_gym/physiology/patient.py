"""Patients: the parameters that make one simulated person differ from another.

A :class:`Patient` is a frozen record of anthropometry, seating, muscle strength and
tone, motor control and armband parameters. :func:`sample_patient` draws one from the
documented distributions of :data:`POPULATION` with a seed; the named sets
(:data:`PATIENT_SETS`) are fixed lists of seeds, so the same id always gives the same
patient, bit for bit. ``"default"`` is the population's mean patient.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from rehab_gym.physiology.muscles import N_MUSCLES


@dataclass(frozen=True)
class Patient:
    """One simulated patient (device frame, SI units).

    Attributes:
        patient_id: name, e.g. ``"default"``, ``"train-003"``, ``"test-017"``.
        height_m, mass_kg: body size; arm segments follow Winter's proportions.
        shoulder_m: right shoulder joint centre ``(x, y, z)``; the patient sits at +z
            facing the device, so the right shoulder is at +x.
        strength: per-muscle factor on the maximal isometric forces (1 = unimpaired).
        comfort_hand_m: hand position ``(x, y, z)`` at which every muscle is at its
            optimal fibre length (the posture the patient's muscles are adapted to).
        flexor_tone: passive force of the elbow flexors at full stretch, as a fraction
            of their maximal force (MuJoCo ``fpmax``; spastic hypertonia raises it).
        extensor_tone: the same for all other muscles.
        co_contraction: activation added to every muscle (stiffening by co-contraction).
        feedback_delay_s: sensorimotor delay of the patient's feedback loop.
        stiffness_hz: natural frequency of the patient's feedback loop (hand tracking).
        damping_ratio: damping ratio of that loop.
        motor_noise: signal-dependent noise, std of the relative excitation error.
        emg_gain: per-channel gain of the armband (skin contact, electrode fit).
        emg_rotation_rad: armband rotation about the arm axis from its nominal placement.
        emg_noise_counts: sensor noise std (armband counts).
        emg_offset_counts: per-channel DC offset (counts).
    """

    patient_id: str
    height_m: float = 1.70
    mass_kg: float = 72.0
    shoulder_m: tuple[float, float, float] = (0.0, 0.22, 0.36)
    strength: tuple[float, ...] = (0.6,) * N_MUSCLES
    comfort_hand_m: tuple[float, float, float] = (0.01, 0.0, 0.01)
    flexor_tone: float = 1.0
    extensor_tone: float = 0.8
    co_contraction: float = 0.02
    feedback_delay_s: float = 0.04
    stiffness_hz: float = 1.2
    damping_ratio: float = 0.8
    motor_noise: float = 0.08
    emg_gain: tuple[float, ...] = (1.0,) * 8
    emg_rotation_rad: float = 0.0
    emg_noise_counts: float = 1.0
    emg_offset_counts: tuple[float, ...] = (0.0,) * 8
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if len(self.strength) != N_MUSCLES:
            raise ValueError(f"strength needs {N_MUSCLES} factors, got {len(self.strength)}")
        if any(not (0.05 <= s <= 2.0) for s in self.strength):
            raise ValueError(f"strength factors must lie in [0.05, 2], got {self.strength}")
        if not (0.0 <= self.feedback_delay_s <= 0.2):
            raise ValueError(f"feedback delay must be 0-0.2 s, got {self.feedback_delay_s}")
        if self.stiffness_hz <= 0 or self.damping_ratio <= 0:
            raise ValueError("stiffness_hz and damping_ratio must be positive")
        if len(self.emg_gain) != 8 or len(self.emg_offset_counts) != 8:
            raise ValueError("emg_gain and emg_offset_counts need 8 channels each")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("extra")
        return d

    @property
    def fingerprint(self) -> str:
        """A short hash of every parameter, to tell patients apart in results."""
        text = repr(sorted(self.to_dict().items()))
        return hashlib.sha256(text.encode()).hexdigest()[:12]


@dataclass(frozen=True)
class Distribution:
    """Documented population distributions (means and spreads)."""

    height_m: tuple[float, float] = (1.70, 0.08)  # normal (mean, sd), clipped 1.50-1.95
    bmi: tuple[float, float] = (25.0, 3.0)  # normal, clipped 18-35; mass = bmi * h^2
    shoulder_offset_m: tuple[float, float, float] = (0.04, 0.025, 0.025)  # normal sd per axis
    strength_overall: tuple[float, float] = (0.3, 1.0)  # uniform: impairment level
    strength_per_muscle_sd: float = 0.35  # lognormal sd around the overall level
    comfort_sd_m: tuple[float, float, float] = (0.04, 0.05, 0.04)  # normal sd per axis
    flexor_tone: tuple[float, float] = (0.5, 2.0)  # uniform
    extensor_tone: tuple[float, float] = (0.5, 1.2)  # uniform
    co_contraction: tuple[float, float] = (0.0, 0.05)  # uniform
    feedback_delay_s: tuple[float, float] = (0.03, 0.06)  # uniform
    stiffness_hz: tuple[float, float] = (0.8, 1.6)  # uniform
    motor_noise: tuple[float, float] = (0.04, 0.12)  # uniform
    emg_gain_sd: float = 0.2  # lognormal sd per channel
    emg_rotation_sd_rad: float = 0.35  # normal (about 20 degrees)
    emg_noise_counts: tuple[float, float] = (0.5, 2.0)  # uniform
    emg_offset_sd_counts: float = 1.0  # normal per channel


POPULATION = Distribution()
DEFAULT_PATIENT = Patient("default")

#: named sets: (seed base, size). Seeds are ``base + index``; sets never overlap.
PATIENT_SETS: dict[str, tuple[int, int]] = {
    "train": (10_000, 64),
    "validation": (20_000, 8),
    "test": (30_000, 24),
}


def sample_patient(
    seed: int, patient_id: str | None = None, dist: Distribution = POPULATION
) -> Patient:
    """Draw one patient from ``dist`` with its own RNG seeded by ``seed``."""
    rng = np.random.default_rng(seed)
    base = DEFAULT_PATIENT
    h = float(np.clip(rng.normal(*dist.height_m), 1.50, 1.95))
    bmi = float(np.clip(rng.normal(*dist.bmi), 18.0, 35.0))
    scale = h / base.height_m  # the seat puts bigger people's shoulders further away
    shoulder = np.asarray(base.shoulder_m) * scale + rng.normal(0.0, dist.shoulder_offset_m)
    overall = rng.uniform(*dist.strength_overall)
    strength = np.clip(
        overall * rng.lognormal(0.0, dist.strength_per_muscle_sd, N_MUSCLES), 0.05, 2.0
    )
    comfort = np.asarray(base.comfort_hand_m) + rng.normal(0.0, dist.comfort_sd_m)
    return Patient(
        patient_id=patient_id or f"seed-{seed}",
        height_m=h,
        mass_kg=bmi * h**2,
        shoulder_m=tuple(float(v) for v in shoulder),  # type: ignore[arg-type]
        strength=tuple(float(v) for v in strength),
        comfort_hand_m=tuple(float(v) for v in comfort),  # type: ignore[arg-type]
        flexor_tone=float(rng.uniform(*dist.flexor_tone)),
        extensor_tone=float(rng.uniform(*dist.extensor_tone)),
        co_contraction=float(rng.uniform(*dist.co_contraction)),
        feedback_delay_s=float(rng.uniform(*dist.feedback_delay_s)),
        stiffness_hz=float(rng.uniform(*dist.stiffness_hz)),
        damping_ratio=base.damping_ratio,
        motor_noise=float(rng.uniform(*dist.motor_noise)),
        emg_gain=tuple(float(v) for v in rng.lognormal(0.0, dist.emg_gain_sd, 8)),
        emg_rotation_rad=float(rng.normal(0.0, dist.emg_rotation_sd_rad)),
        emg_noise_counts=float(rng.uniform(*dist.emg_noise_counts)),
        emg_offset_counts=tuple(float(v) for v in rng.normal(0.0, dist.emg_offset_sd_counts, 8)),
    )


def patient_set(name: str) -> list[Patient]:
    """All patients of the named set (``train``, ``validation``, ``test``)."""
    if name not in PATIENT_SETS:
        raise ValueError(f"unknown patient set {name!r}; choose from {sorted(PATIENT_SETS)}")
    base, size = PATIENT_SETS[name]
    return [sample_patient(base + i, f"{name}-{i:03d}") for i in range(size)]


def get_patient(patient_id: str) -> Patient:
    """The patient named ``patient_id``: ``default`` or ``<set>-<index>`` (e.g. ``test-004``)."""
    if patient_id == "default":
        return DEFAULT_PATIENT
    name, _, index = patient_id.rpartition("-")
    if name not in PATIENT_SETS or not index.isdigit():
        sets = ", ".join(f"{k}-000..{k}-{v[1] - 1:03d}" for k, v in PATIENT_SETS.items())
        raise ValueError(f"unknown patient {patient_id!r}; use 'default' or one of {sets}")
    base, size = PATIENT_SETS[name]
    i = int(index)
    if i >= size:
        raise ValueError(f"patient set {name!r} has {size} patients (0-{size - 1}), not {i}")
    return sample_patient(base + i, f"{name}-{i:03d}")


def resolve_patients(spec: str | Patient) -> list[Patient]:
    """The patients ``spec`` names: a set (``train``, ...), an id, or a ``Patient`` itself."""
    if isinstance(spec, Patient):
        return [spec]
    if not isinstance(spec, str):
        raise ValueError(f"patients must be a set name, a patient id or a Patient, got {spec!r}")
    if spec in PATIENT_SETS:
        return patient_set(spec)
    try:
        return [get_patient(spec)]
    except ValueError:
        raise ValueError(
            f"unknown patients {spec!r}: use a set ({', '.join(PATIENT_SETS)}), "
            "'default' or a patient id such as 'test-003'"
        ) from None
