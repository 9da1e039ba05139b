"""Trained agents over seeds: grouping a comparison's models by seed folder, rliable's
IQM and intervals against independent computations, and the command."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from rehab_gym.agents.aggregate import adaptation, aggregate, method_of, seed_groups
from rehab_gym.cli import main

PATIENTS = [f"test-{i:03d}" for i in range(6)]


def _episodes(rng: np.random.Generator) -> list[dict]:
    """fixed (0 by definition), a baseline and a three-seed PPO; test-002's gap is
    undefined (the fixed circle at the oracle's effort) for every policy."""
    rows = []
    specs = {"fixed": None, "bo": None}
    specs.update({f"ppo:models/a/seed_{s}/best/best_model.zip": s for s in (2, 0, 1)})
    for spec in specs:
        for p in PATIENTS:
            gap = None if p == "test-002" else (0.0 if spec == "fixed" else float(rng.uniform()))
            rows.append({"policy": spec.split(":")[0], "policy_spec": spec, "patient": p,
                         "gap_closed": gap, "effort_truth": float(rng.uniform()),
                         "final_center_error_mm": float(rng.uniform(0, 50))})  # fmt: skip
    return rows


def test_a_seed_folder_makes_the_method_and_the_run() -> None:
    spec = "ppo:m/seed_12/best/best_model.zip"
    assert method_of(spec) == ("ppo:m/seed_*/best/best_model.zip", 12)
    assert method_of("bo") == ("bo", None)
    assert method_of("ppo:m/best_model.zip") == ("ppo:m/best_model.zip", None)
    assert method_of("ppo:seed_3.zip") == ("ppo:seed_3.zip", None)  # a file, not a folder
    with pytest.raises(ValueError, match="more than one"):
        method_of("ppo:a/seed_1/seed_2/m.zip")


def test_seed_groups_are_runs_by_seed_times_patients_with_a_defined_gap() -> None:
    rows = _episodes(np.random.default_rng(0))
    groups = seed_groups(rows)
    assert list(groups) == ["fixed", "bo", "ppo:models/a/seed_*/best/best_model.zip"]
    ppo = groups["ppo:models/a/seed_*/best/best_model.zip"]
    assert ppo.shape == (3, 5) and groups["bo"].shape == (1, 5)
    kept = [p for p in PATIENTS if p != "test-002"]
    for s in range(3):  # row s is seed s, whatever order the comparison ran them in
        want = [r["gap_closed"] for r in rows
                if r["policy_spec"] == f"ppo:models/a/seed_{s}/best/best_model.zip"
                and r["patient"] in kept]  # fmt: skip
        assert ppo[s].tolist() == want
    with pytest.raises(ValueError, match="seed 1 has no session of patient test-005"):
        seed_groups([r for r in rows if not (r["patient"] == "test-005" and "seed_1" in
                                             r["policy_spec"])])  # fmt: skip
    with pytest.raises(ValueError, match="appears twice"):
        seed_groups([*rows, rows[-1]])


def test_iqm_and_mean_with_intervals_agree_with_direct_computation() -> None:
    rng = np.random.default_rng(1)
    spread = rng.normal(0.5, 0.3, (3, 24))
    scores = {"spread": spread, "constant": np.full((1, 24), 0.25)}
    out = aggregate(scores, reps=500)
    s = out["spread"]
    # the IQM is the 25 % trimmed mean of all runs x patients (scipy, a second method)
    assert s["iqm"] == pytest.approx(stats.trim_mean(spread.ravel(), 0.25), rel=1e-12)
    assert s["mean"] == pytest.approx(spread.mean(), rel=1e-12)
    assert s["run_means"] == pytest.approx(spread.mean(axis=1).tolist())
    for key in ("iqm", "mean"):
        lo, hi = s[f"{key}_ci95"]
        assert lo < s[key] < hi and spread.min() < lo and hi < spread.max()
    # the mean's interval is about the normal one, 1.96 standard errors over 72 values
    se = spread.std(ddof=1) / np.sqrt(spread.size)
    assert s["mean_ci95"][1] - s["mean_ci95"][0] == pytest.approx(2 * 1.96 * se, rel=0.3)
    c = out["constant"]
    assert c["iqm"] == c["mean"] == 0.25 and c["iqm_ci95"] == [0.25, 0.25]
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    assert aggregate(scores, reps=500) == out  # seeded: the same intervals again
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002 (left as it was)


def test_the_aggregate_command(tmp_path, capsys) -> None:
    path = tmp_path / "compare.json"
    path.write_text(json.dumps({"episodes": _episodes(np.random.default_rng(0))}))
    plot = tmp_path / "new" / "folder" / "profiles.png"  # folders made as needed
    assert main(["aggregate", str(path), "--plot", str(plot), "--json", "--reps", "200"]) == 0
    out = json.loads(capsys.readouterr().out)
    methods = out["methods"]
    assert methods["ppo:models/a/seed_*/best/best_model.zip"]["runs"] == 3
    assert methods["fixed"]["iqm"] == 0.0 and methods["bo"]["patients"] == 5
    assert plot.stat().st_size > 10_000
    assert main(["aggregate", str(path), "--reps", "200"]) == 0
    text = capsys.readouterr().out
    assert "3 runs x 5" in text and "IQM" in text
    assert "paired gap_closed, ppo:models/a/seed_*/best/best_model.zip - other" in text
    for content, needle in (("{", "is not JSON"), ('{"x": 1}', "no episodes")):
        path.write_text(content)
        assert main(["aggregate", str(path)]) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1
    assert main(["aggregate", str(path), "--faults"]) == 2
    assert "compare --faults" in capsys.readouterr().err


def test_the_intervals_resample_patients_and_keep_the_iqm_apart_from_the_mean() -> None:
    """A one-run method still gets an interval (the patients are resampled), and with
    outliers the IQM's interval stays with the IQM, apart from the mean's."""
    rng = np.random.default_rng(2)
    one_run = rng.normal(0.5, 0.2, (1, 24))
    skewed = rng.normal(0.6, 0.05, (3, 24))
    skewed[:, :2] = -4.0  # two patients where every seed fails badly
    lucky = skewed.copy()
    lucky[:, :2] = 9.0  # ... or two where the score is (impossibly) far above the rest
    out = aggregate({"one run": one_run, "skewed": skewed, "lucky": lucky}, reps=500)
    lo, hi = out["one run"]["mean_ci95"]
    assert hi - lo > 0.05
    for name, outside in (("skewed", -4.0), ("lucky", 9.0)):
        s = out[name]
        assert abs(s["mean"] - 0.6) > 0.3 and s["iqm"] == pytest.approx(0.6, abs=0.02)
        lo, hi = s["iqm_ci95"]
        assert 0.5 < lo <= s["iqm"] <= hi < 0.7  # the IQM's own interval, not the mean's
        mlo, mhi = s["mean_ci95"]
        assert mlo <= s["mean"] <= mhi and (mlo < 0.0 if outside < 0 else mhi > 1.0)
    # the default seed is 0; another seed gives other intervals
    assert aggregate({"skewed": skewed}, reps=200) == aggregate({"skewed": skewed}, 200, 0)
    assert aggregate({"skewed": skewed}, 200, 1) != aggregate({"skewed": skewed}, 200, 0)


def test_a_row_without_a_policy_spec_is_grouped_by_its_policy_name() -> None:
    rows = [{"policy": name, "patient": p, "gap_closed": 0.5}
            for name in ("A", "B") for p in PATIENTS]  # fmt: skip
    groups = seed_groups(rows)
    assert list(groups) == ["A", "B"] and groups["A"].shape == (1, 6)


def test_the_profile_figure_shows_the_fraction_above_each_threshold() -> None:
    """Each method's line is the fraction of its runs x patients with gap_closed above
    tau, computed here directly; the legend names the methods in order, the thresholds
    span the worst score to 1.05."""
    import matplotlib.pyplot as plt

    from rehab_gym.agents.aggregate import performance_profile_figure

    rng = np.random.default_rng(3)
    scores = {"low": rng.uniform(-0.8, 0.4, (2, 10)), "high": rng.uniform(0.2, 1.0, (3, 10))}
    fig = performance_profile_figure(scores, reps=100)
    ax = fig.axes[0]
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    assert len(lines) == 2
    for line, x in zip(lines, scores.values(), strict=True):
        taus, fraction = line.get_xdata(), line.get_ydata()
        assert taus[0] == pytest.approx(min(-0.5, scores["low"].min()))
        assert taus[-1] == pytest.approx(1.05)
        direct = [(x > t).mean() for t in taus]
        np.testing.assert_allclose(fraction, direct)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["low", "high"]
    colors = [h.get_color() for h in ax.get_legend().legend_handles]
    assert colors == [ln.get_color() for ln in lines] and colors[0] != colors[1]
    assert "tau" in ax.get_xlabel() and "fraction" in ax.get_ylabel()
    # dotted guides at the fixed circle (0) and the oracle (1)
    guides = sorted(ln.get_xdata()[0] for ln in ax.get_lines() if len(ln.get_xdata()) == 2)
    assert guides == [0.0, 1.0]
    # a band for each method (the seeds resampled), the same band every time (seeded)
    bands = [c.get_paths()[0].vertices for c in ax.collections]
    assert len(bands) == 2
    again = performance_profile_figure(scores, reps=100)
    for a, b in zip(bands, again.axes[0].collections, strict=True):
        np.testing.assert_array_equal(a, b.get_paths()[0].vertices)
    plt.close(fig)
    plt.close(again)
    # scores all above -0.5: the thresholds still start there
    fig = performance_profile_figure({"a": np.full((1, 4), 0.3)}, reps=10)
    assert fig.axes[0].get_lines()[0].get_xdata()[0] == -0.5
    plt.close(fig)


def test_adaptation_counts_wins_over_the_population_and_pairs_patients() -> None:
    """Hand-made sessions of 4 patients: the population centre (one run) and two seeds
    of an agent; the counts are by hand, the interval is scipy's one-sample t-test."""
    pop_effort, pop_gap = [1.0, 2.0, 3.0, 4.0], [0.1, 0.2, 0.3, 0.4]
    agent = {
        0: ([0.5, 3.0, 2.0, 5.0], [0.9, 0.1, 0.5, 0.3], [10.0, 20.0, 30.0, 40.0]),
        1: ([0.9, 1.0, 4.0, 3.0], [0.7, 0.5, 0.1, 0.6], [0.0, 0.0, 0.0, 20.0]),
    }
    rows = [
        {
            "policy": "PopulationCircle",
            "policy_spec": "population",
            "patient": f"p{i}",
            "effort_truth": pop_effort[i],
            "gap_closed": pop_gap[i],
            "final_center_error_mm": 5.0,
        }
        for i in range(4)
    ]
    for s, (effort, gap, err) in agent.items():
        rows += [
            {
                "policy": f"PPO(seed_{s}/best_model)",
                "policy_spec": f"ppo:m/seed_{s}/b.zip",
                "patient": f"p{i}",
                "effort_truth": effort[i],
                "gap_closed": gap[i],
                "final_center_error_mm": err[i],
            }
            for i in range(4)
        ]
    out = adaptation(rows)
    ppo = out["ppo:m/seed_*/b.zip"]
    # seed 0 beats the population on p0 and p2, seed 1 on p0, p1 and p3: 5 of 8
    assert ppo["beats_reference"] == 5 / 8
    assert ppo["final_center_error_mm"] == 120.0 / 8
    assert out["population"]["beats_reference"] is None
    assert out["population"]["final_center_error_mm"] == 5.0
    d = np.array([(0.9 + 0.7) / 2 - 0.1, (0.1 + 0.5) / 2 - 0.2, (0.5 + 0.1) / 2 - 0.3,
                  (0.3 + 0.6) / 2 - 0.4])  # fmt: skip
    want = stats.ttest_1samp(d, 0.0).confidence_interval(0.95)
    got = ppo["paired_gap_closed"]["population"]
    assert got["n"] == 4 and got["mean"] == pytest.approx(d.mean(), abs=1e-12)
    assert got["ci95"] == pytest.approx([want.low, want.high], abs=1e-12)
    back = out["population"]["paired_gap_closed"]["ppo:m/seed_*/b.zip"]
    assert back["mean"] == pytest.approx(-d.mean(), abs=1e-12)
    # without the population centre in the comparison there is nothing to beat
    alone = adaptation([r for r in rows if r["policy"] != "PopulationCircle"])
    assert alone["ppo:m/seed_*/b.zip"]["beats_reference"] is None
    assert alone["ppo:m/seed_*/b.zip"]["reference"] is None
    assert ppo["reference"] == "PopulationCircle"


POP = np.array([0.01, 0.005, -0.002])  # the population centre, off the origin


def _session(policy, patient, final, oracle, spec=True, **more):
    row = {"policy": policy, "patient": patient, "effort_truth": 1.0, "gap_closed": 0.0,
           "final_center_error_mm": 0.0, "final_center_m": None if final is None else
           (POP + final).tolist(), "oracle_center_m": None if oracle is None else
           (POP + oracle).tolist(), **more}  # fmt: skip
    if spec:
        row["policy_spec"] = "population" if policy == "PopulationCircle" else policy
    return row


def _toward_rows(methods):
    """The population centre's sessions and ``methods`` ({name: {patient: offset}}) on
    three patients whose oracles lie 40 mm above, 20 mm below and 15 mm beside the
    population centre (offsets from it, in m)."""
    oracle = {
        "p0": np.array([0.0, 0.04, 0.0]),
        "p1": np.array([0.0, -0.02, 0.0]),
        "p2": np.array([0.015, 0.0, 0.0]),
    }
    rows = [_session("PopulationCircle", p, np.zeros(3), o) for p, o in oracle.items()]
    for name, finals in methods.items():
        rows += [_session(name, p, np.asarray(c), oracle[p]) for p, c in finals.items()]
    return rows


# 10, 30 and 5 mm toward; +10, -10 and 0 mm
FOLLOWS = {"p0": [0.003, 0.01, 0.0], "p1": [0.0, -0.03, 0.0], "p2": [0.005, 0.0, 0.0]}
SHIFTED = {"p0": [0.0, 0.01, 0.0], "p1": [0.0, 0.01, 0.0], "p2": [0.0, 0.01, 0.0]}


def test_the_move_toward_each_patients_oracle_is_measured_from_the_population_centre() -> None:
    """An agent that follows each patient's oracle moves toward both, a constant shift
    toward one and away from the other (numbers by hand, in mm; the population centre
    is off the origin, so a sum where a difference belongs shows)."""
    out = adaptation(_toward_rows({"follows": FOLLOWS, "shifted": SHIFTED}))
    assert out["follows"]["toward_oracle_mm"] == pytest.approx((10.0 + 30.0 + 5.0) / 3)
    assert out["shifted"]["toward_oracle_mm"] == pytest.approx(0.0, abs=1e-9)
    # |c - o|: follows p0 30.1 mm < 40, p1 10 < 20, p2 10 < 15; shifted p0 30 < 40,
    # p1 30 > 20, p2 18.0 > 15
    assert out["follows"]["closer_than_reference"] == 1.0
    assert out["shifted"]["closer_than_reference"] == pytest.approx(1 / 3)
    for key in ("toward_oracle_mm", "toward_oracle_mm_runs", "closer_than_reference"):
        assert out["population"][key] is None
    assert out["follows"]["reference"] == "PopulationCircle"
    # a session ending at the population centre is as far from the oracle: not closer
    still = adaptation(_toward_rows({"still": {p: [0.0, 0.0, 0.0] for p in FOLLOWS}}))
    assert still["still"]["closer_than_reference"] == 0.0
    assert still["still"]["toward_oracle_mm"] == 0.0


def test_an_oracle_at_the_population_centre_has_no_direction() -> None:
    rows = _toward_rows({"shifted": SHIFTED})
    rows.append(_session("PopulationCircle", "p3", np.zeros(3), np.zeros(3)))
    rows.append(_session("shifted", "p3", np.array([0.0, 0.01, 0.0]), np.zeros(3)))
    again = adaptation(rows)["shifted"]
    assert again["toward_oracle_mm"] == pytest.approx(0.0, abs=1e-9)  # p3 left out
    assert again["closer_than_reference"] == pytest.approx(1 / 4)  # p0 of p0 .. p3
    # where every oracle is the population centre there is no move to measure
    only = [r for r in rows if r["patient"] == "p3"]
    alone = adaptation(only)["shifted"]
    assert alone["toward_oracle_mm"] is None and alone["closer_than_reference"] == 0.0


def test_sessions_without_centres_are_left_out_not_an_error() -> None:
    """A patient whose population session has no centre, listed first, and a session
    without its oracle's centre: both left out, the rest measured as before."""
    rows = _toward_rows({"follows": FOLLOWS})
    first = [
        _session("PopulationCircle", "q", None, np.zeros(3)),
        _session("follows", "q", np.array([0.0, 0.01, 0.0]), np.zeros(3)),
        _session("follows", "p0", np.array([0.0, 0.04, 0.0]), None),
    ]
    out = adaptation(first + rows)["follows"]
    assert out["toward_oracle_mm"] == pytest.approx(15.0)
    assert out["closer_than_reference"] == 1.0
    bare = [{k: v for k, v in r.items() if k != "final_center_m"} for r in rows]
    assert adaptation(bare)["follows"]["toward_oracle_mm"] is None


def test_each_seed_moves_on_its_own() -> None:
    """Two seeds of one configuration, seed 1 listed first: each seed's mean move, in
    the seeds' order; the rows' policy names stand in for a missing policy spec."""
    seeds = {1: SHIFTED, 0: FOLLOWS}
    for spec in (True, False):
        rows = _toward_rows({})
        if not spec:
            rows = [{k: v for k, v in r.items() if k != "policy_spec"} for r in rows]
        for k, finals in seeds.items():
            rows += [
                _session(f"ppo:m/seed_{k}/b.zip", p, np.asarray(c), np.asarray(o) - POP, spec)
                for p, c, o in ((q, finals[q], r["oracle_center_m"]) for q, r in
                                zip(("p0", "p1"), rows[:2], strict=True))
            ]  # fmt: skip
        out = adaptation(rows)["ppo:m/seed_*/b.zip"]
        assert out["toward_oracle_mm_runs"] == pytest.approx([20.0, 0.0])  # seed 0, then 1
        assert out["toward_oracle_mm"] == pytest.approx(10.0)


def test_a_tie_with_the_population_is_not_a_win_and_two_patients_make_a_pair() -> None:
    """``beats_reference`` counts only a lower effort; a paired difference needs two
    common patients, found past another method with one."""
    rows = [
        {"policy": "PopulationCircle", "policy_spec": "population", "patient": p,
         "effort_truth": 1.0, "gap_closed": g, "final_center_error_mm": 0.0}
        for p, g in (("a", 0.1), ("b", 0.3))
    ]  # fmt: skip
    rows.append({**rows[0], "policy": "lonely", "policy_spec": "lonely", "gap_closed": 0.2})
    rows += [
        {**rows[i], "policy": "agent", "policy_spec": "agent", "effort_truth": e,
         "gap_closed": g}
        for i, e, g in ((0, 1.0, 0.5), (1, 0.5, 0.6))
    ]  # fmt: skip
    rows.insert(0, rows.pop(2))  # "lonely" first: the pairs go on past it
    out = adaptation(rows)
    assert out["agent"]["beats_reference"] == 0.5  # a tie on "a", a win on "b"
    assert "lonely" not in out["agent"]["paired_gap_closed"]  # one common patient
    pair = out["agent"]["paired_gap_closed"]["population"]
    assert pair["n"] == 2 and pair["mean"] == pytest.approx(((0.5 - 0.1) + (0.6 - 0.3)) / 2)
    # grouped by the policy's name where a row has no spec
    bare = [{k: v for k, v in r.items() if k != "policy_spec"} for r in rows]
    assert set(adaptation(bare)) == {"PopulationCircle", "lonely", "agent"}
