"""A simulated 8-channel EMG armband (Myo class, 200 Hz, int8 counts).

Each muscle's surface signal is band-limited Gaussian noise (4th-order Butterworth,
20-90 Hz) whose standard deviation is proportional to its activation -- the classical
amplitude-modulated noise model of surface EMG (Shwedyk et al. 1977; Hogan & Mann
1980). The armband is worn round the upper arm: electrode ``c`` sits at angle
``2 pi c / 8 + rotation`` and picks up muscle ``m`` with weight::

    W[c, m] = depth[m] * exp(-wrap(angle_c - angle_m)^2 / (2 * SPREAD^2))

(crosstalk falls with angular distance; deep or remote muscles are seen weakly).
Channel ``c`` records ``gain_c * sum_m W[c, m] * AMPLITUDE * a_m * n_m + offset_c +
noise``, rounded and clipped to the int8 range like the real armband's raw stream.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from rehab_gym.paper import EMG_CHANNELS, EMG_SAMPLE_RATE_HZ
from rehab_gym.physiology.muscles import MUSCLE_NAMES
from rehab_gym.physiology.patient import Patient

#: angular position (rad, 0 = anterior, increasing laterally) and depth weight per muscle
MUSCLE_SITES: dict[str, tuple[float, float]] = {
    "deltoid_anterior": (5.9, 0.45),
    "deltoid_posterior": (2.9, 0.40),
    "pectoralis_major": (5.3, 0.30),
    "infraspinatus": (3.3, 0.25),
    "biceps": (0.0, 1.00),
    "triceps_long": (3.6, 0.90),
    "brachialis": (0.6, 0.60),
    "triceps_lateral": (2.3, 0.85),
}
SPREAD_RAD = 0.6
#: signal std (counts) of a unit-weight channel at full activation
AMPLITUDE_COUNTS = 60.0
BAND_HZ = (20.0, 90.0)
COUNT_RANGE = (-128, 127)
#: the band-pass filter settles on this many samples (1 s at 200 Hz) before a recording
SETTLE_SAMPLES = 200
#: the carriers are generated in blocks of this many samples (10 s at 200 Hz); the
#: samples do not depend on it (one stream, one filter state), only the cost per sample
BLOCK = 2000


def mixing_matrix(rotation_rad: float = 0.0) -> NDArray[np.float64]:
    """``W`` of shape (8 channels, 8 muscles) for an armband turned by ``rotation_rad``."""
    angles = 2 * np.pi * np.arange(EMG_CHANNELS) / EMG_CHANNELS + rotation_rad
    site = np.array([MUSCLE_SITES[m][0] for m in MUSCLE_NAMES])
    depth = np.array([MUSCLE_SITES[m][1] for m in MUSCLE_NAMES])
    diff = np.angle(np.exp(1j * (angles[:, None] - site[None, :])))
    return depth[None, :] * np.exp(-(diff**2) / (2 * SPREAD_RAD**2))


def armband_counts(
    activation: NDArray[np.float64],
    carrier: NDArray[np.float64],
    noise: NDArray[np.float64],
    gain: NDArray[np.float64],
    mixing_t: NDArray[np.float64],
    offset: NDArray[np.float64],
) -> NDArray[np.int8]:
    """Raw counts (n, 8 channels) from activations, unit carriers and sensor noise (n, 8)
    (see the module docstring); ``mixing_t`` is ``W`` transposed.

    Plain NumPy on purpose: the session's compiled interval compiles this same function.
    """
    raw = gain * ((AMPLITUDE_COUNTS * activation * carrier) @ mixing_t) + offset + noise
    return np.minimum(np.maximum(np.rint(raw), COUNT_RANGE[0]), COUNT_RANGE[1]).astype(np.int8)


class Armband:
    """Turns muscle activations into raw armband counts (200 Hz samples, one or a block).

    Args:
        patient: supplies the armband's rotation, gains, offsets and sensor noise.
        rng: the generator the armband's draws come from (``None``: none yet; pass one to
            :meth:`reset` before sampling). The muscle carriers and the sensor noise each
            get their own stream, spawned from it, so a recording does not depend on how
            it is cut into blocks.
    """

    def __init__(self, patient: Patient, rng: np.random.Generator | None = None) -> None:
        self.rate_hz = EMG_SAMPLE_RATE_HZ
        self.mixing = mixing_matrix(patient.emg_rotation_rad)
        self.mixing_t = np.ascontiguousarray(self.mixing.T)
        self.gain = np.asarray(patient.emg_gain, dtype=float)
        self.offset = np.asarray(patient.emg_offset_counts, dtype=float)
        self.noise_std = float(patient.emg_noise_counts)
        self._sos = signal.butter(4, BAND_HZ, btype="bandpass", fs=self.rate_hz, output="sos")
        impulse = signal.sosfilt(self._sos, np.r_[1.0, np.zeros(4095)])
        self._unit = 1.0 / float(np.sqrt(np.sum(impulse**2)))  # unit-variance output
        self._carrier_rng: np.random.Generator | None = None
        self._sensor_rng: np.random.Generator | None = None
        if rng is not None:
            self.reset(rng)

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Start a new recording; with ``rng``, draw from new streams spawned from it."""
        if rng is not None:
            self._carrier_rng, self._sensor_rng = rng.spawn(2)
        if self._carrier_rng is None:
            raise RuntimeError("the armband has no generator: reset it with one")
        self._zi = np.zeros((self._sos.shape[0], 2, len(MUSCLE_NAMES)))
        self._block = np.empty((0, len(MUSCLE_NAMES)))
        self._pos = 0
        # settle the band-pass filter so the first samples already have full variance
        self._carriers(SETTLE_SAMPLES)
        self._pos = len(self._block)

    def _carriers(self, n: int) -> None:
        assert self._carrier_rng is not None
        white = self._carrier_rng.standard_normal((n, len(MUSCLE_NAMES)))
        out, self._zi = signal.sosfilt(self._sos, white, axis=0, zi=self._zi)
        self._block = out * self._unit
        self._pos = 0

    def sample(self, activation: NDArray[np.float64]) -> NDArray[np.int8]:
        """One raw sample (8 counts) for the muscles' current activations."""
        return self.samples(np.asarray(activation, dtype=float)[None, :])[0]

    def samples(
        self,
        activation: NDArray[np.float64],
        *,
        gain_scale: NDArray[np.float64] | None = None,
        noise_scale: NDArray[np.float64] | None = None,
        stuck: NDArray[np.float64] | None = None,
    ) -> NDArray[np.int8]:
        """Raw samples (n, 8 counts) for a series of activations (n, 8 muscles), at 200 Hz.

        The sensor faults of :mod:`rehab_gym.faults`, each ``(n, 8)`` when given: a lifted
        electrode's ``gain_scale`` multiplies its gain and ``noise_scale`` its sensor noise;
        a nonzero ``stuck`` is the count a saturated channel reads instead. The draws are
        the same with and without them.
        """
        act = np.asarray(activation, dtype=float)
        carrier, noise = self.draw(len(act))
        gain = self.gain if gain_scale is None else self.gain * gain_scale
        if noise_scale is not None:
            noise *= noise_scale
        raw = armband_counts(act, carrier, noise, gain, self.mixing_t, self.offset)
        if stuck is not None:
            held = stuck != 0.0
            raw[held] = stuck[held]
        return raw

    def draw(self, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The random parts of the next ``n`` samples: the muscles' unit carriers (n, 8;
        read-only: it may be a view of the generated block) and the sensor noise (n, 8
        counts). :meth:`samples` draws them and applies
        :func:`armband_counts`; the session's compiled interval does the same."""
        if self._pos + n <= len(self._block):  # within the current block: a view of it
            carrier = self._block[self._pos : self._pos + n]
            self._pos += n
        else:
            carrier = np.empty((n, len(MUSCLE_NAMES)))
            filled = 0
            while filled < n:
                if self._pos >= len(self._block):
                    self._carriers(BLOCK)
                take = min(n - filled, len(self._block) - self._pos)
                carrier[filled : filled + take] = self._block[self._pos : self._pos + take]
                self._pos += take
                filled += take
        if self._sensor_rng is None:
            raise RuntimeError("the armband has no generator: reset it with one")
        noise = self._sensor_rng.standard_normal((n, EMG_CHANNELS))
        noise *= self.noise_std
        return carrier, noise

    def mvc_amplitude(self) -> NDArray[np.float64]:
        """Expected rectified amplitude (counts) per channel with every muscle fully active.

        ``E|x| = sqrt(2/pi) * std`` for a Gaussian; used to normalise EMG to the maximal
        voluntary contraction.
        """
        std = self.gain * AMPLITUDE_COUNTS * np.sqrt(np.sum(self.mixing**2, axis=1))
        return np.sqrt(2.0 / np.pi) * std
