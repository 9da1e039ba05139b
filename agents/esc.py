"""Extremum seeking of the circle's centre (``--policies esc``).

Classical perturbation-based extremum seeking (Ariyur & Krstić 2003; in rehabilitation
Kumar et al. 2020 lowered EMG by 26 % this way), on the observed N_EMG/MVC:

* **dither**: the commanded centre is the estimate ``c_hat`` plus a sinusoid per axis,
  ``a_i sin(2 pi f_i t)``, at distinct frequencies (``frequencies_hz``) so the three
  gradient components separate;
* **high-pass**: the cost's slow mean is removed, ``J - eta`` with
  ``d eta/dt = (J - eta) / tau_hp``;
* **demodulation**: ``g_i = (2 / a_i) (J - eta) sin(2 pi f_i (t - lag))`` estimates
  ``dJ/dc_i``, low-passed with time constant ``tau_lp``; ``lag`` covers the decision
  interval the N_EMG averages over and the EMG filter's delay;
* **integration**: ``c_hat`` moves down the estimated gradient,
  ``d u/dt = -gain * g_u`` in the centre region scaled to the unit cube (``g_u`` the
  gradient in those units), and is kept where the dithered circle stays in the region.

The dither's peak speed (about 16 mm/s with the defaults) stays below the centre's rate
limit (20 mm/s), so the commanded centre follows it. The gain was chosen on six
``train`` patients among 0.3, 0.6, 1.5 and 3 (the smallest did least harm: with one
decision's N_EMG as noisy as it is, larger gains chase noise); never tuned on
validation or test patients. All are parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym.agents.episodes import (
    N_EMG,
    EpisodeStates,
    EpisodicPolicy,
    as_action_map,
    observed_center,
)


@dataclass
class _EscState:
    u_hat: NDArray[np.float64] | None = None  # the estimate, unit-cube coordinates
    eta: float | None = None
    grad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    path: list[tuple[float, tuple[float, float, float]]] = field(default_factory=list)


class ExtremumSeeking(EpisodicPolicy[_EscState]):
    """Perturbation-based extremum seeking of the centre (see the module docstring).

    Args:
        env_or_map: the environment or its action map.
        amplitude_m: dither amplitude per axis (x, y, z), m.
        frequencies_hz: dither frequency per axis, Hz (distinct).
        gain: integrator gain, unit cube per second per unit of N_EMG/MVC gradient.
        tau_hp: the high-pass filter's time constant, s.
        tau_lp: the gradient's low-pass time constant, s.
        lag_s: delay between the commanded centre and the N_EMG it shows, s.
    """

    name = "ExtremumSeeking"

    def __init__(
        self,
        env_or_map: Any,
        amplitude_m: tuple[float, float, float] = (0.006, 0.012, 0.005),
        frequencies_hz: tuple[float, float, float] = (0.2, 0.15, 0.3),
        gain: float = 0.3,
        tau_hp: float = 2.0,
        tau_lp: float = 2.0,
        lag_s: float = 0.15,
    ) -> None:
        self.action_map = as_action_map(env_or_map)
        self.amplitude = np.asarray(amplitude_m, dtype=float)
        self.frequencies = np.asarray(frequencies_hz, dtype=float)
        if self.amplitude.shape != (3,) or self.frequencies.shape != (3,):
            raise ValueError("amplitude_m and frequencies_hz need one value per axis (x, y, z)")
        if np.any(self.amplitude <= 0) or np.any(self.frequencies <= 0):
            raise ValueError("dither amplitudes and frequencies must be positive")
        if len(set(self.frequencies.tolist())) != 3:
            raise ValueError(f"the dither frequencies must be distinct, got {frequencies_hz}")
        region = self.action_map.region
        self._lo = region.lo
        flat = region.hi <= region.lo  # a prescription as wide as the box leaves one centre
        self._span = np.where(flat, 1.0, region.hi - region.lo)
        # the estimate stays where the dithered centre is still in the region (on a flat
        # axis, at the region's one value)
        margin = np.minimum(self.amplitude / self._span, 0.5)
        self._u_lo = np.where(flat, 0.0, margin)
        self._u_hi = np.where(flat, 0.0, 1.0 - margin)
        self.gain, self.tau_hp, self.tau_lp = float(gain), float(tau_hp), float(tau_lp)
        self.lag_s = float(lag_s)
        peak = float(np.linalg.norm(2 * math.pi * self.frequencies * self.amplitude))
        if peak >= self.action_map.max_center_speed:
            raise ValueError(
                f"the dither's peak speed {peak * 1e3:.1f} mm/s must stay below the centre's "
                f"rate limit {self.action_map.max_center_speed * 1e3:.1f} mm/s"
            )
        self._episodes: EpisodeStates[_EscState] = EpisodeStates(
            _EscState, self.action_map.session_s, self.action_map.decision_s
        )

    def dither(self, t: float) -> NDArray[np.float64]:
        """The dither offset (m) at session time ``t``."""
        return self.amplitude * np.sin(2 * math.pi * self.frequencies * t)

    def act(self, ep: _EscState, row: NDArray[np.float64], t: float) -> NDArray[np.float32]:
        am, dt = self.action_map, self.action_map.decision_s
        now = observed_center(am, row)
        ep.path.append((t, (float(now[0]), float(now[1]), float(now[2]))))
        if ep.u_hat is None:  # the session starts at the origin
            start = (am.project(np.zeros(3)) - self._lo) / self._span
            ep.u_hat = np.clip(start, self._u_lo, self._u_hi)
        else:
            cost = float(row[N_EMG])  # N_EMG of the interval that just ended
            ep.eta = cost if ep.eta is None else ep.eta + (cost - ep.eta) * dt / self.tau_hp
            phase = 2 * math.pi * self.frequencies * (t - 0.5 * dt - self.lag_s)
            g = (2.0 / self.amplitude) * (cost - ep.eta) * np.sin(phase)  # dJ/dc, per m
            ep.grad += (g - ep.grad) * dt / self.tau_lp
            ep.u_hat = np.clip(
                ep.u_hat - self.gain * (ep.grad * self._span) * dt, self._u_lo, self._u_hi
            )
        target = self._lo + ep.u_hat * self._span + self.dither(t + dt)
        return am.circle_to_action(target, am.prescribed_radius)

    def estimate(self) -> NDArray[np.float64] | None:
        """The current estimate of the least-effort centre (first environment), m."""
        states = self._episodes.states
        if not states or states[0].u_hat is None:
            return None
        return self._lo + states[0].u_hat * self._span
