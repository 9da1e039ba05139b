"""Compare policies on patients: effort at equal range of motion, and the gap closed.

Every policy plays one session per patient on the same seed. The table shows the mean
and standard deviation over patients of the session's observed N_EMG/MVC (what the
reward sees), its ground-truth effort ``effort_truth`` (mean squared activation, never
observed), the regret against the oracle, ``gap_closed`` = (fixed - policy) /
(fixed - oracle) per patient, the final centre's distance from the oracle's, tracking,
the commanded radius (effort is comparable only at equal radius), time outside the box,
peak device force, time saturated and the return; then ``gap_closed`` with its 95 %
confidence interval and paired differences against the paper's baseline.

``--env RehabCircle-v1`` runs the contest at the prescribed radius (the default
policies there: fixed, population, baseline, dwell, bo, esc, probe, oracle).
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

from rehab_gym.cli.common import (
    add_oracle_cache_argument,
    check_output_file,
    check_output_folder,
    emit_json,
    make_parent_folder,
    positive_float,
    seed,
    warn,
)

NAME = "compare"
HELP = "evaluate policies (fixed, baseline, oracle, trained agents) on held-out patients"


V0_POLICIES = "fixed,baseline,oracle"
V1_POLICIES = "fixed,population,baseline,dwell,bo,esc,probe,oracle"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--env",
        default="RehabCircle-v0",
        choices=("RehabCircle-v0", "RehabCircle-v1"),
        help="environment version (default RehabCircle-v0)",
    )
    p.add_argument("--patients", default="test", help="set (test, validation, train) or an id")
    p.add_argument("--n-patients", type=int, metavar="N", help="only the first N of the set")
    p.add_argument(
        "--policies",
        default=None,
        help=f"comma list of fixed, population, baseline, dwell, bo, esc, probe, oracle, "
        f"ppo:MODEL.zip, sac:MODEL.zip (default: {V0_POLICIES} on v0, {V1_POLICIES} on v1)",
    )
    p.add_argument(
        "--session",
        type=positive_float,
        default=60.0,
        metavar="S",
        help="session length (s), default 60",
    )
    p.add_argument("--seed", type=seed, default=0, help="seed of the first patient's session")
    p.add_argument(
        "--jobs", type=int, default=2, help="processes, or a local Ray's CPUs (default 2)"
    )
    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="where the patient x policy sessions run: this machine's processes (default) "
        "or Ray tasks (needs rehab_gym[ray])",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="with --backend ray: the cluster to join (e.g. ray://head:10001 or auto); "
        "without it a local Ray on 127.0.0.1 is started and stopped",
    )
    add_oracle_cache_argument(
        p,
        "oracle circles kept between runs (default: the committed table; "
        "missing patients are computed and added)",
    )
    p.add_argument("--out", type=Path, metavar="FILE", help="also write the JSON result here")
    p.add_argument("--plots", type=Path, metavar="DIR", help="write figures into DIR")
    p.add_argument(
        "--learning-curve",
        type=Path,
        action="append",
        metavar="RUN_DIR",
        help="with --plots: plot this training run's evaluations (or, for a folder of "
        "seed_<s> runs, every seed and their mean) against the compared policies' mean "
        "returns; repeat it to draw several runs in one figure",
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="exit 1 unless the claims true by construction hold: v0: oracle effort <= "
        "fixed and its return the best; v1: the oracle's effort "
        "at most every policy's on every patient (1e-3), population below fixed on train "
        "patients, every radius the prescription",
    )
    p.add_argument(
        "--faults",
        default="off",
        choices=("off", "mild", "moderate", "severe"),
        help="also run every policy with the sensors failing (rehab_gym.faults presets) "
        "and report each one's gap_closed beside the fault-free sessions of the same "
        "patients and seeds",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args],
            capture_output=True,
            text=True,
            check=False,
            cwd=Path(__file__).resolve().parent,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def _git_commit() -> str | None:
    return _git("rev-parse", "HEAD") or None


def _git_dirty() -> bool | None:
    """Whether tracked files differ from the commit (``None`` outside a git checkout)."""
    status = _git("status", "--porcelain", "--untracked-files=no")
    return None if status is None else bool(status)


def _patients(spec: str, n: int | None):  # type: ignore[no-untyped-def]
    from rehab_gym.physiology.patient import resolve_patients

    pats = resolve_patients(spec)
    if n is not None:
        if n < 1:
            raise ValueError(f"--n-patients must be at least 1, got {n}")
        if n > len(pats):
            raise ValueError(
                f"--n-patients {n}: {spec!r} names {len(pats)} patient"
                + ("s" if len(pats) != 1 else "")
            )
        pats = pats[:n]
    return pats


def run(args: argparse.Namespace) -> int:
    from rehab_gym import __version__
    from rehab_gym.agents.compare import (
        TABLE_METRICS,
        UNGUIDED_TRACKING_MM,
        compare,
        jsonable,
        summary,
        unguided_patients,
    )
    from rehab_gym.agents.registry import parse_policies

    v1 = args.env == "RehabCircle-v1"
    if args.policies is not None and not args.policies.strip():
        raise ValueError("--policies is empty: name at least one policy (or leave it out)")
    policies = parse_policies(args.policies or (V1_POLICIES if v1 else V0_POLICIES))
    # where the results go, before the sessions run, not after
    if args.out is not None:
        check_output_file(args.out, "--out")
    if args.plots is not None:
        check_output_folder(args.plots, "--plots")
    if args.learning_curve is not None and args.plots is None:
        raise ValueError("--learning-curve draws into --plots: give --plots DIR too")
    if args.jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
    if args.address is not None and args.backend != "ray":
        raise ValueError("--address is only for --backend ray")
    if args.backend == "ray":
        import importlib.util

        if importlib.util.find_spec("ray") is None:
            raise ValueError("--backend ray needs Ray: pip install 'rehab_gym[ray]'")
    patients = _patients(args.patients, args.n_patients)
    if args.learning_curve is not None:  # before the sessions run, not after
        from rehab_gym.plots.learning_curve import GROUND_TRUTH_REFUSED, ground_truth_runs

        odd = ground_truth_runs(args.learning_curve)
        if odd:
            raise ValueError(f"--learning-curve {', '.join(odd)}: {GROUND_TRUTH_REFUSED}")
    if "baseline" in policies and args.session <= 21.0:
        raise ValueError(f"--session {args.session}: the baseline's 21 s assessment needs longer")
    comp = compare(
        patients,
        policies,
        env_id=args.env,
        seed=args.seed,
        jobs=args.jobs,
        oracle_cache=args.oracle_cache,
        env_kwargs={"session_s": args.session},
        backend=args.backend,
        address=args.address,
    )
    table = summary(comp)
    result = {
        "env_id": args.env,
        "patients": comp.patients,
        "session_s": args.session,
        "policies": table,
        "episodes": comp.episodes,
        "provenance": {
            "package_version": __version__,
            "git_commit": _git_commit(),
            "git_dirty": _git_dirty(),
            "seeds": [args.seed + i for i in range(len(patients))],
            "policies_requested": policies,
            "backend": args.backend,
            "patient_fingerprints": {p.patient_id: p.fingerprint for p in patients},
        },
    }
    unguided = unguided_patients(comp)
    result["unguided_patients"] = unguided
    if args.faults != "off":
        from rehab_gym.faults import SensorFaults

        faulty = compare(
            patients, policies, env_id=args.env, seed=args.seed, jobs=args.jobs,
            oracle_cache=args.oracle_cache,
            env_kwargs={"session_s": args.session, "faults": args.faults},
            backend=args.backend, address=args.address,
        )  # fmt: skip
        result["faults"] = {
            "preset": args.faults,
            "settings": SensorFaults.preset(args.faults).to_dict(),
            "robustness": _robustness(table, summary(faulty), faulty),
            "episodes": faulty.episodes,
        }
    check_failures = []
    if args.check:
        check_failures = _check_v1(comp, table) if v1 else _check(table)
    result["check"] = {"requested": args.check, "failures": check_failures}
    if args.plots is not None:
        from rehab_gym.plots.compare import plot_comparison

        result["plots"] = [str(p) for p in plot_comparison(comp, args.plots)]
        if v1:
            from rehab_gym.plots.compare import plot_center_paths

            result["plots"].append(str(plot_center_paths(comp, args.plots / "center_paths.png")))
        if args.learning_curve is not None:
            from rehab_gym.plots.learning_curve import plot_learning_curve

            refs = {e["policy"]: e["episode_return_mean"] for e in table}
            curve = plot_learning_curve(
                args.learning_curve, refs, args.plots / "learning_curve.png", args.patients,
                reference_decisions=_decisions(args.env, args.session),
            )  # fmt: skip
            result["learning_curve"] = curve
            result["plots"].append(curve["plot"])
    if args.out is not None:
        import json

        from rehab_gym.io_utils import atomic_write_text

        make_parent_folder(args.out)
        atomic_write_text(args.out, json.dumps(jsonable(result), indent=1, allow_nan=False))
    if args.json:
        emit_json(jsonable(result))
    else:
        _print_table(table, TABLE_METRICS, comp)
        if "faults" in result:
            _print_robustness(result["faults"])
    for u in unguided:
        warn(
            f"{u['patient']}: the device did not guide this patient (every session tracked "
            f"worse than {UNGUIDED_TRACKING_MM:g} mm RMS, best {u['best_tracking_rmse_mm']:.1f} "
            f"mm, torque saturated up to {u['max_saturation_s']:.1f} s); its efforts are "
            "kept in the table but are not those of a therapy circle"
        )
    for f in check_failures:
        warn(f"check failed: {f}")
    return 1 if check_failures else 0


def _decisions(env_id: str, session_s: float) -> int:
    """Decisions in a session of ``session_s`` at the environment's default decision
    length (the compare's sessions), as the environment counts them."""
    import inspect
    import math

    from rehab_gym.agents.train import env_class

    decision_s = inspect.signature(env_class(env_id)).parameters["decision_s"].default
    return math.ceil(session_s / decision_s - 1e-9)


def _robustness(clean, faulty, comp) -> list[dict]:  # type: ignore[no-untyped-def]
    """Per policy: gap_closed without and with the faults (the same patients and seeds),
    failed sessions, non-finite returns and the faults counted, per session."""
    import math

    by = {e["policy"]: e for e in faulty}
    rows = []
    for e in clean:
        f = by[e["policy"]]
        eps = [x for x in comp.episodes if x["policy"] == e["policy"]]
        counts: dict[str, float] = {}
        for x in eps:
            for k, v in (x.get("faults") or {}).items():
                counts[k] = counts.get(k, 0.0) + v / len(eps)
        rows.append({
            "policy": e["policy"],
            "gap_closed_mean": e["gap_closed_mean"], "gap_closed_pooled": e["gap_closed_pooled"],
            "faults_gap_closed_mean": f["gap_closed_mean"],
            "faults_gap_closed_ci95": f["gap_closed_ci95"],
            "faults_gap_closed_pooled": f["gap_closed_pooled"],
            "change_mean": f["gap_closed_mean"] - e["gap_closed_mean"],
            "failed_sessions": sum(bool(x["failed"]) for x in eps),
            "non_finite_returns": sum(not math.isfinite(x["episode_return"]) for x in eps),
            "faults_per_session": counts,
        })  # fmt: skip
    return rows


def _print_robustness(faults) -> None:  # type: ignore[no-untyped-def]
    print(
        f"\nwith the sensors failing ({faults['preset']}): gap_closed mean (pooled), the same "
        "patients and seeds without and with the faults"
    )
    header = ["policy", "without", "with faults", "change", "failed", "faults per session"]
    rows = [header]
    for r in faults["robustness"]:
        c = r["faults_per_session"]
        rows.append([
            r["policy"],
            f"{r['gap_closed_mean']:+.3f} ({r['gap_closed_pooled']:+.3f})",
            f"{r['faults_gap_closed_mean']:+.3f} ({r['faults_gap_closed_pooled']:+.3f})",
            f"{r['change_mean']:+.3f}",
            str(r["failed_sessions"]),
            f"{c.get('lost_emg_packets', 0):.0f} packets lost, "
            f"{c.get('lifted_channel_ticks', 0):.0f} lifted / "
            f"{c.get('saturated_channel_ticks', 0):.0f} stuck channel-ticks, "
            f"{c.get('tip_dropout', 0):.1f} tip dropouts",
        ])  # fmt: skip
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    for r in rows:
        print("  ".join(x.ljust(w) for x, w in zip(r, widths, strict=True)))


def _print_table(table, metrics, comp) -> None:  # type: ignore[no-untyped-def]
    print(
        f"{comp.env_id}: {len(comp.patients)} patients ({comp.patients[0]} .. "
        f"{comp.patients[-1]}), mean ± sd over patients"
    )
    header = ["policy"] + [label for _, label, _ in metrics]
    rows = [header]
    for entry in table:
        row = [entry["policy"]]
        for key, _, fmt in metrics:
            mean, sd = entry[key + "_mean"], entry[key + "_sd"]
            row.append(
                "-" if mean != mean else f"{fmt.format(mean)} ± {fmt.format(sd).lstrip('+')}"
            )
        rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    print(
        "\ngap_closed = (fixed - policy) / (fixed - oracle) of effort_truth, mean [95% CI] "
        "over patients; pooled = the same of the means"
    )
    for entry in table:
        print(
            f"  {entry['policy']}: {entry['gap_closed_mean']:+.3f} "
            f"{_interval(entry['gap_closed_ci95'], '+.3f')} over {entry['gap_closed_n']} "
            f"patients; pooled {entry['gap_closed_pooled']:+.3f}"
        )
    ref = "NestedPolynomialBaseline"
    if any(f"paired_vs_{ref}" in e for e in table):
        print(f"\npaired difference vs {ref}, mean [95% CI]:")
    for entry in table:
        pv = entry.get(f"paired_vs_{ref}")
        if not pv:
            continue
        parts = [
            f"{k} {v['mean']:+.4f} {_interval(v['ci95'], '+.4f')}"
            for k, v in pv.items()
            if k in ("effort_truth", "gap_closed", "radius_m")
        ]
        print(f"  {entry['policy']}: " + "; ".join(parts))


def _interval(ci: list[float], fmt: str) -> str:
    """A 95 % interval as the tables print it; ``[no CI: under 2 patients]`` where it
    is undefined (NaN: :func:`~rehab_gym.agents.compare.mean_ci95` of fewer than two)."""
    lo, hi = ci
    if lo != lo or hi != hi:
        return "[no CI: under 2 patients]"
    return f"[{lo:{fmt}}, {hi:{fmt}}]"


def _check(table) -> list[str]:  # type: ignore[no-untyped-def]
    by = {e["policy"]: e for e in table}
    need = ("FixedCircle", "NestedPolynomialBaseline", "OracleCircle")
    if not all(n in by for n in need):
        return ["--check needs the fixed, baseline and oracle policies"]
    fixed, base, orc = (by[n] for n in need)
    # Whether the paper's baseline beats the fixed circle is what the comparison
    # measures, not a claim it checks: over the 24 test patients the paired difference's
    # interval holds zero, and on test-000 the fit's box-constrained minimum lands on an
    # unexplored corner (README, "The v0 comparison").
    failures = []
    if not orc["effort_truth_mean"] <= fixed["effort_truth_mean"]:
        failures.append("the oracle's effort is above the fixed circle's at the same radius")
    best_other = max(fixed["episode_return_mean"], base["episode_return_mean"])
    if not orc["episode_return_mean"] >= best_other:
        failures.append(
            f"the oracle's return {orc['episode_return_mean']:.1f} is below {best_other:.1f}"
        )
    return failures


def _check_v1(comp, table) -> list[str]:  # type: ignore[no-untyped-def]
    """The claims of a v1 comparison that hold by construction (see ``--check``)."""
    failures = []
    by = {e["policy"]: e for e in table}
    for e in comp.episodes:
        if e["effort_truth"] < e["oracle_effort_truth"] - 1e-3:
            failures.append(
                f"{e['policy']} on {e['patient']}: effort {e['effort_truth']:.4f} below the "
                f"oracle's {e['oracle_effort_truth']:.4f}"
            )
        if abs(e["radius_m"] - 0.05) > 1e-9 or abs(e["final_radius_m"] - 0.05) > 1e-9:
            failures.append(f"{e['policy']} on {e['patient']}: radius {e['radius_m']} m, not 0.05")
    train = all(p.startswith("train-") for p in comp.patients)
    if train and "PopulationCircle" in by and "FixedCircle" in by:
        pop, fixed = by["PopulationCircle"], by["FixedCircle"]
        if not pop["effort_truth_mean"] < fixed["effort_truth_mean"]:
            failures.append(
                f"population effort {pop['effort_truth_mean']:.4f} is not below the fixed "
                f"circle's {fixed['effort_truth_mean']:.4f} on the train patients"
            )
    return failures
