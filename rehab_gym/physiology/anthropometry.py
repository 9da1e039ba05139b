"""Arm segment lengths, masses and inertias from body height and mass.

Fractions from Winter, *Biomechanics and Motor Control of Human Movement* (4th ed.,
2009), Table 4.1: segment mass as a fraction of body mass, segment length as a fraction
of body height, centre of mass and radius of gyration (about the centre of mass) as
fractions of segment length from the proximal joint.
"""

from __future__ import annotations

from dataclasses import dataclass

#: (mass fraction of body mass, length fraction of height, COM fraction, gyration fraction)
WINTER_UPPER_ARM = (0.028, 0.186, 0.436, 0.322)
WINTER_FOREARM = (0.016, 0.146, 0.430, 0.303)
WINTER_HAND = (0.006, 0.108, 0.506, 0.297)
#: the stylus is gripped at the palm's centre, this fraction of the hand's length
GRIP_FRACTION_OF_HAND = 0.45


@dataclass(frozen=True)
class Segment:
    """A rigid arm segment: mass (kg), length (m), COM distance (m), gyration radius (m)."""

    mass: float
    length: float
    com: float
    gyration: float

    @property
    def inertia_transverse(self) -> float:
        """Moment of inertia about a transverse axis through the COM (kg m^2)."""
        return self.mass * self.gyration**2


def _segment(fractions: tuple[float, float, float, float], height: float, mass: float) -> Segment:
    fm, fl, fc, fg = fractions
    length = fl * height
    return Segment(mass=fm * mass, length=length, com=fc * length, gyration=fg * length)


@dataclass(frozen=True)
class ArmSegments:
    """Upper arm, forearm and hand of one person (Winter's proportions)."""

    upper_arm: Segment
    forearm: Segment
    hand: Segment

    @classmethod
    def from_body(cls, height_m: float, mass_kg: float) -> ArmSegments:
        if not (1.2 <= height_m <= 2.2):
            raise ValueError(f"body height {height_m} m is outside the supported 1.2-2.2 m")
        if not (30.0 <= mass_kg <= 200.0):
            raise ValueError(f"body mass {mass_kg} kg is outside the supported 30-200 kg")
        return cls(
            _segment(WINTER_UPPER_ARM, height_m, mass_kg),
            _segment(WINTER_FOREARM, height_m, mass_kg),
            _segment(WINTER_HAND, height_m, mass_kg),
        )

    @property
    def grip_distance(self) -> float:
        """Elbow-to-grip distance (m): the forearm plus the grip point in the hand."""
        return self.forearm.length + GRIP_FRACTION_OF_HAND * self.hand.length
