"""How much each sensor fault moves the paper's offline result (on demand, not a test).

For every patient of a group, the vertical-spiral assessment is recorded without faults
and with each kind of fault alone (the moderate preset's episode lengths, every session
having it), then with the whole moderate and severe presets; each recording goes through
``characterize``. Printed: per setting, how far the least-effort point (the fitted
minimum) and the paper's adapted circle moved from the fault-free recording's, the median
and the worst over the patients, and how many moved more than 10 mm; the first row is the
same without faults but with another seed (other sensor and motor noise), the scale the
faults' rows compare with. The faults of
patient ``i`` are drawn from seed ``i``, so the patients see different fault episodes.

    .venv/bin/python scripts/assessment_faults.py --patients test [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace

import numpy as np

from rehab_gym.assessment import run_assessment
from rehab_gym.characterization import CharacterizationError, characterize
from rehab_gym.faults import PRESETS, FaultKind, SensorFaults
from rehab_gym.physiology.patient import resolve_patients

KINDS = ("packet_loss", "lifted_electrode", "saturated_channel", "tip_dropout")
MOVED_M = 0.01
#: the "another seed" row's seed offset: the sensor noise and motor noise differ
NOISE_SEED = 1000


def settings() -> dict[str, SensorFaults]:
    """Each kind alone, certain to occur, with the moderate preset's episodes; then the
    moderate and severe presets."""
    moderate = PRESETS["moderate"]
    out = {}
    for kind in KINDS:
        k: FaultKind = getattr(moderate, kind)
        out[f"{kind} only"] = replace(SensorFaults(), **{kind: replace(k, probability=1.0)})
    out["moderate preset"] = moderate
    out["severe preset"] = PRESETS["severe"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patients", default="test", help="a group or patient ids")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    patients = resolve_patients(args.patients)
    rows: dict[str, dict[str, list[float]]] = {}
    # the scale of comparison first: the same patient's assessment with other sensor noise
    cases: dict[str, SensorFaults | None] = {"no faults, another seed": None, **settings()}
    for i, p in enumerate(patients):
        clean = characterize(run_assessment(p, seed=i))
        for name, faults in cases.items():
            r = rows.setdefault(name, {"minimum_m": [], "circle_m": [], "failed": []})
            seed = i + NOISE_SEED if faults is None else i
            try:
                c = characterize(run_assessment(p, seed=seed, faults=faults))
            except CharacterizationError as err:
                r["failed"].append(1.0)
                print(f"{p.patient_id} {name}: {err}", file=sys.stderr)
                continue
            r["minimum_m"].append(float(np.linalg.norm(c.minimum.point - clean.minimum.point)))
            r["circle_m"].append(
                float(np.linalg.norm(np.subtract(c.circle.center, clean.circle.center)))
            )
        print(f"{p.patient_id} done", file=sys.stderr, flush=True)
    table = {}
    for name, r in rows.items():
        m, c = np.array(r["minimum_m"]), np.array(r["circle_m"])
        table[name] = {
            "patients": len(patients),
            "failed": len(r["failed"]),
            "minimum_moved_median_mm": 1e3 * float(np.median(m)),
            "minimum_moved_max_mm": 1e3 * float(np.max(m)),
            "circle_moved_median_mm": 1e3 * float(np.median(c)),
            "circle_moved_max_mm": 1e3 * float(np.max(c)),
            "circle_moved_over_10mm": int((c > MOVED_M).sum()),
        }
    if args.json:
        print(json.dumps(table, indent=1))
        return 0
    print(
        "| setting | minimum moved, median / max (mm) | circle moved, median / max (mm) "
        "| circles moved > 10 mm | refused |"
    )
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, t in table.items():
        print(
            f"| {name} | {t['minimum_moved_median_mm']:.1f} / {t['minimum_moved_max_mm']:.1f} "
            f"| {t['circle_moved_median_mm']:.1f} / {t['circle_moved_max_mm']:.1f} "
            f"| {t['circle_moved_over_10mm']} of {t['patients']} | {t['failed']} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
