"""Sensor faults as a real device and armband have them, for the simulator (off by default).

A Bluetooth armband drops packets, electrodes lift off or saturate, and the device's
position stream drops out. :class:`SensorFaults` says, for each kind, how likely it is
in a session and how long it lasts (:class:`FaultKind`); at every reset the environment
draws the session's :class:`FaultPlan` from a generator of its own, spawned from the
episode's, so the patient, the noise and every other draw are the same with and without
faults: a comparison with faults on is paired with the same sessions without them.

The kinds and what they do:

* ``packet_loss``: bursts of 200 Hz EMG packets never arrive (all 8 channels). The
  kernel filter skips them (its state is held; nothing is interpolated across a gap)
  and the interval's means are over the packets that arrived. An interval with none
  keeps the previous interval's values.
* ``lifted_electrode``: one channel's electrode lifts: its gain falls to
  :attr:`SensorFaults.lifted_gain` of its own and its sensor noise rises
  :attr:`SensorFaults.lifted_noise` times.
* ``saturated_channel``: one channel is stuck at +127 or -127 counts.
* ``tip_dropout``: the tip's position and velocity do not reach the policy; the
  observation keeps the last ones that did. The device's own servo loop (its encoders)
  is not affected.

With faults on, the observation carries a validity mask (1 valid, 0 not), placed
before its last three entries (N_EMG, its session mean, time), which so keep their
places counted from the end (``env.obs_fields`` names every entry): one entry per EMG
channel (0 when, during the interval, no packet arrived or the channel was lifted or
stuck) and one for the tip. It says which readings to trust, never what the
true values were. Every fault is counted in ``info["faults"]``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym.paper import EMG_CHANNELS

#: counts a saturated channel is stuck at (either sign)
STUCK_COUNTS = 127.0


@dataclass(frozen=True)
class FaultKind:
    """How one kind of fault occurs in a session.

    Args:
        probability: chance that a session has this fault at all.
        duration_s: ``(shortest, longest)`` length of one episode of it (uniform).
        per_minute: episodes per minute (a Poisson process over the session) when it
            occurs; 0 means exactly one episode, starting uniformly in the session.
    """

    probability: float = 0.0
    duration_s: tuple[float, float] = (0.0, 0.0)
    per_minute: float = 0.0

    def __post_init__(self) -> None:
        lo, hi = self.duration_s
        if not (0.0 <= self.probability <= 1.0):
            raise ValueError(f"a fault's probability must be in [0, 1], got {self.probability}")
        if not (0.0 <= lo <= hi and math.isfinite(hi)):
            raise ValueError(
                f"a fault's duration_s must be 0 <= shortest <= longest, got {self.duration_s}"
            )
        if not (self.per_minute >= 0.0 and math.isfinite(self.per_minute)):
            raise ValueError(f"a fault's per_minute must be >= 0, got {self.per_minute}")

    def episodes(self, rng: np.random.Generator, session_s: float) -> list[tuple[float, float]]:
        """``(start, end)`` times (s) of this kind's episodes in one session."""
        if self.probability == 0.0 or rng.random() >= self.probability:
            return []
        if self.per_minute == 0.0:
            starts = [float(rng.uniform(0.0, session_s))]
        else:
            n = int(rng.poisson(self.per_minute * session_s / 60.0))
            starts = sorted(float(t) for t in rng.uniform(0.0, session_s, n))
        return [(t, t + float(rng.uniform(*self.duration_s))) for t in starts]


@dataclass(frozen=True)
class SensorFaults:
    """The faults of the simulated sensors: one :class:`FaultKind` each (module docstring).

    ``SensorFaults.preset("moderate")`` (or ``faults="moderate"`` to an environment)
    gives the documented presets :data:`PRESETS`; a mapping of these fields (as from a
    spec's JSON) works too.
    """

    packet_loss: FaultKind = field(default_factory=FaultKind)
    lifted_electrode: FaultKind = field(default_factory=FaultKind)
    saturated_channel: FaultKind = field(default_factory=FaultKind)
    tip_dropout: FaultKind = field(default_factory=FaultKind)
    #: a lifted electrode's gain, as a fraction of its own
    lifted_gain: float = 0.2
    #: how many times a lifted electrode's sensor noise rises
    lifted_noise: float = 5.0

    def __post_init__(self) -> None:
        for name in ("packet_loss", "lifted_electrode", "saturated_channel", "tip_dropout"):
            if not isinstance(getattr(self, name), FaultKind):
                raise TypeError(f"SensorFaults.{name} must be a FaultKind")
        if not (0.0 <= self.lifted_gain <= 1.0):
            raise ValueError(f"lifted_gain must be in [0, 1], got {self.lifted_gain}")
        if not (self.lifted_noise >= 1.0 and math.isfinite(self.lifted_noise)):
            raise ValueError(f"lifted_noise must be >= 1, got {self.lifted_noise}")

    @classmethod
    def preset(cls, name: str) -> SensorFaults:
        if name not in PRESETS:
            raise ValueError(f"faults: no preset {name!r}; choose from off, {', '.join(PRESETS)}")
        return PRESETS[name]

    @classmethod
    def coerce(cls, value: Any) -> SensorFaults | None:
        """``None``/``"off"`` (no faults), a preset's name, a :class:`SensorFaults`, or a
        mapping of its fields (each kind a mapping of :class:`FaultKind`'s fields)."""
        if value is None or value == "off":
            return None
        if isinstance(value, SensorFaults):
            return value
        if isinstance(value, str):
            return cls.preset(value)
        if isinstance(value, Mapping):
            known = {f.name for f in fields(cls)}
            unknown = set(value) - known
            if unknown:
                raise ValueError(
                    f"faults: unknown keys {sorted(unknown)}; allowed: {', '.join(sorted(known))}"
                )
            kw: dict[str, Any] = {}
            for k, v in value.items():
                if isinstance(v, Mapping):
                    v = dict(v)
                    if "duration_s" in v:
                        v["duration_s"] = tuple(v["duration_s"])
                    v = FaultKind(**v)
                kw[k] = v
            return cls(**kw)
        raise ValueError(
            f"faults must be None, 'off', a preset ({', '.join(PRESETS)}), a SensorFaults "
            f"or a mapping, got {type(value).__name__}"
        )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able mapping :meth:`coerce` takes back."""
        return asdict(self)

    def plan(
        self, rng: np.random.Generator, session_s: float, tick_s: float, decision_s: float
    ) -> FaultPlan:
        """The faults of one session, tick by tick (EMG) and decision by decision (tip)."""
        n_ticks = math.ceil(session_s / tick_s - 1e-9)
        n_decisions = math.ceil(session_s / decision_s - 1e-9)
        t_tick = np.arange(n_ticks) * tick_s
        t_dec = np.arange(n_decisions) * decision_s
        received = np.ones(n_ticks, np.bool_)
        gain = np.ones((n_ticks, EMG_CHANNELS))
        noise = np.ones((n_ticks, EMG_CHANNELS))
        stuck = np.zeros((n_ticks, EMG_CHANNELS))
        tip_ok = np.ones(n_decisions, np.bool_)
        for t0, t1 in self.packet_loss.episodes(rng, session_s):
            received[(t_tick >= t0) & (t_tick < t1)] = False
        for t0, t1 in self.lifted_electrode.episodes(rng, session_s):
            c = int(rng.integers(EMG_CHANNELS))
            rows = (t_tick >= t0) & (t_tick < t1)
            gain[rows, c] = self.lifted_gain
            noise[rows, c] = self.lifted_noise
        for t0, t1 in self.saturated_channel.episodes(rng, session_s):
            c = int(rng.integers(EMG_CHANNELS))
            stuck[(t_tick >= t0) & (t_tick < t1), c] = STUCK_COUNTS * (
                1 if rng.random() < 0.5 else -1
            )
        for t0, t1 in self.tip_dropout.episodes(rng, session_s):
            # a decision's reading is lost when the dropout covers the decision's end
            end = t_dec + decision_s
            tip_ok[(end > t0) & (end <= t1 + 1e-12)] = False
        return FaultPlan(received, gain, noise, stuck, tip_ok)


@dataclass(frozen=True)
class FaultPlan:
    """One session's faults: per 200 Hz tick whether the EMG packet arrived, each
    channel's gain and noise factors and stuck value (0: not stuck); per decision whether
    the tip's reading arrived."""

    received: NDArray[np.bool_]
    gain_scale: NDArray[np.float64]
    noise_scale: NDArray[np.float64]
    stuck: NDArray[np.float64]
    tip_ok: NDArray[np.bool_]

    def interval(self, tick0: int, n_ticks: int) -> IntervalFaults:
        """The EMG faults of ticks ``tick0 .. tick0 + n_ticks`` (past the plan: none)."""
        sl = slice(tick0, tick0 + n_ticks)
        got = self.received[sl]
        pad = n_ticks - got.shape[0]
        if pad == 0:
            return IntervalFaults(
                got.copy(), self.gain_scale[sl].copy(), self.noise_scale[sl].copy(),
                self.stuck[sl].copy(),
            )  # fmt: skip
        ch = self.gain_scale.shape[1]
        return IntervalFaults(
            np.r_[got, np.ones(pad, np.bool_)],
            np.vstack([self.gain_scale[sl], np.ones((pad, ch))]),
            np.vstack([self.noise_scale[sl], np.ones((pad, ch))]),
            np.vstack([self.stuck[sl], np.zeros((pad, ch))]),
        )


@dataclass(frozen=True)
class IntervalFaults:
    """The EMG faults of one interval's ticks (see :class:`FaultPlan`)."""

    received: NDArray[np.bool_]
    gain_scale: NDArray[np.float64]
    noise_scale: NDArray[np.float64]
    stuck: NDArray[np.float64]

    def channel_valid(self) -> NDArray[np.bool_]:
        """Per channel: some packet arrived, and the channel was never lifted or stuck."""
        bad = (self.gain_scale != 1.0) | (self.noise_scale != 1.0) | (self.stuck != 0.0)
        return np.full(bad.shape[1], bool(self.received.any())) & ~bad.any(axis=0)

    def counts(self) -> dict[str, int]:
        """What ``info["faults"]`` counts for the interval."""
        return {
            "lost_emg_packets": int((~self.received).sum()),
            "lifted_channel_ticks": int((self.gain_scale != 1.0).sum()),
            "saturated_channel_ticks": int((self.stuck != 0.0).sum()),
        }


#: the documented presets; probabilities are per session (a session is 60 s by default)
PRESETS: dict[str, SensorFaults] = {
    "mild": SensorFaults(
        packet_loss=FaultKind(0.25, (0.02, 0.2), per_minute=3.0),
        lifted_electrode=FaultKind(0.1, (2.0, 10.0)),
        saturated_channel=FaultKind(0.05, (0.5, 2.0)),
        tip_dropout=FaultKind(0.1, (0.05, 0.3), per_minute=2.0),
    ),
    "moderate": SensorFaults(
        packet_loss=FaultKind(0.5, (0.02, 0.3), per_minute=6.0),
        lifted_electrode=FaultKind(0.25, (5.0, 20.0)),
        saturated_channel=FaultKind(0.15, (1.0, 5.0)),
        tip_dropout=FaultKind(0.25, (0.05, 0.5), per_minute=3.0),
    ),
    "severe": SensorFaults(
        packet_loss=FaultKind(1.0, (0.05, 0.5), per_minute=12.0),
        lifted_electrode=FaultKind(0.6, (10.0, 40.0)),
        saturated_channel=FaultKind(0.4, (2.0, 10.0)),
        tip_dropout=FaultKind(0.6, (0.1, 1.0), per_minute=6.0),
    ),
}
