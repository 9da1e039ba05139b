"""Bayesian optimisation of the circle's centre (``--policies bo``), with BoTorch.

Human-in-the-loop optimisation as labs run it (Ding et al. 2018 found a hip-assistance
setting lowering metabolic cost by 17 % in about 21 min this way): each evaluation is a
dwell on the prescribed circle at one centre (:mod:`rehab_gym.agents.dwelling`), its
cost the dwell's mean N_EMG/MVC (observed, never the ground truth).

* Surrogate: BoTorch's ``SingleTaskGP`` (Matérn-5/2 kernel with one length scale per
  axis, its default priors, a learned noise level) on the centres scaled to the unit
  cube, the costs standardised; hyperparameters by maximum marginal likelihood
  (``fit_gpytorch_mll``).
* Acquisition: expected improvement over the best measured cost, in BoTorch's
  numerically robust log form (``LogExpectedImprovement``: the same maximiser as EI),
  per second of the evaluation it buys: ``log EI(x) - log(travel(x) + settle + dwell)``
  (EI per second, Snoek et al. 2012), so a far centre must promise more to be visited.
  It is maximised over a fixed grid of candidates (:data:`CANDIDATES_PER_AXIS` per axis).
* Budget: ``budget`` dwells in all: the origin (where the session starts), ``initial``
  centres of a fixed space-filling design, then EI's choices. After the budget the
  policy holds the centre of least posterior mean and stays there.

Defaults (``budget=8``, ``initial=2``, ``dwell_s=1.3``, ``settle_s=0.3``) leave about
half of a 60 s session for the held circle; they are parameters, documented here and
in the README, and were chosen on six ``train`` patients (budgets 5, 8 and 11 and
dwells of 1.3 and 1.9 s closed 0.21-0.32 of the gap there; never tuned on validation
or test patients).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym.agents.dwelling import DwellEpisode, DwellingPolicy
from rehab_gym.agents.threads import one_thread

#: candidate centres per axis over which the acquisition and the posterior mean are
#: searched (a grid: deterministic and cheap in three dimensions)
CANDIDATES_PER_AXIS = 9
#: the fixed space-filling start (unit cube): two opposite points of a centred design
INITIAL_DESIGN = ((0.2, 0.15, 0.8), (0.8, 0.85, 0.2))


class BayesianOptimization(DwellingPolicy):
    """Bayesian optimisation of the centre over the dwell measurements (see module doc).

    Args:
        env_or_map: the environment or its action map.
        budget: dwells in all, the origin's included (at least ``initial + 2``).
        initial: dwells of the fixed design after the origin's (at most 2).
        settle_s, dwell_s: see :class:`~rehab_gym.agents.dwelling.DwellingPolicy`.
        seed: seeds the hyperparameter fit's restarts (results are deterministic): the
            fit after n dwells draws from torch's generator seeded with ``seed + n``,
            inside ``torch.random.fork_rng``, so the caller's stream is left as it was.
    """

    name = "BayesianOptimization"

    def __init__(
        self,
        env_or_map: Any,
        budget: int = 8,
        initial: int = 2,
        settle_s: float = 0.3,
        dwell_s: float = 1.3,
        seed: int = 0,
    ) -> None:
        super().__init__(env_or_map, settle_s, dwell_s)
        if not 0 <= initial <= len(INITIAL_DESIGN):
            raise ValueError(f"initial must be 0..{len(INITIAL_DESIGN)}, got {initial}")
        if budget < initial + 2:
            raise ValueError(f"budget must be at least initial + 2 = {initial + 2}, got {budget}")
        self.budget, self.initial, self.seed = int(budget), int(initial), int(seed)
        lo, hi = self.region.lo, self.region.hi
        # the unit cube spans the region; an axis on which the region is one value wide
        # (a prescription as wide as the box) maps every unit coordinate to that value
        self._lo, self._span = lo, hi - lo
        self._divisor = np.where(hi > lo, hi - lo, 1.0)
        g = np.linspace(0.0, 1.0, CANDIDATES_PER_AXIS)
        self._candidates = np.array(list(itertools.product(g, g, g)))

    def _to_unit(self, x: Any) -> NDArray[np.float64]:
        return (np.asarray(x, dtype=float) - self._lo) / self._divisor

    def _from_unit(self, u: Any) -> NDArray[np.float64]:
        return self._lo + np.asarray(u, dtype=float) * self._span

    def _model(self, ep: DwellEpisode) -> Any:
        """The GP fitted to the episode's dwells (cost = -N_EMG, BoTorch maximises)."""
        import torch
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskGP
        from botorch.models.transforms.outcome import Standardize
        from gpytorch.mlls import ExactMarginalLogLikelihood

        x = torch.tensor(self._to_unit([d.center for d in ep.dwells]), dtype=torch.float64)
        y = torch.tensor([[-d.n_emg] for d in ep.dwells], dtype=torch.float64)
        with torch.random.fork_rng():
            torch.manual_seed(self.seed + len(ep.dwells))
            model = SingleTaskGP(x, y, outcome_transform=Standardize(m=1))
            mll = ExactMarginalLogLikelihood(model.likelihood, model)
            try:
                fit_gpytorch_mll(mll)
            except Exception as err:  # keep the prior's hyperparameters, say so
                ep.extra.setdefault("notes", []).append(f"GP fit failed ({err})")
        return model

    def next_center(self, ep: DwellEpisode, t: float) -> NDArray[np.float64] | None:
        with one_thread():
            return self._next_center(ep)

    def _next_center(self, ep: DwellEpisode) -> NDArray[np.float64] | None:
        n = len(ep.dwells)
        if n >= self.budget:
            return None
        if n - 1 < self.initial:
            return self._from_unit(INITIAL_DESIGN[n - 1])
        import torch
        from botorch.acquisition import LogExpectedImprovement

        model = self._model(ep)
        best = max(-d.n_emg for d in ep.dwells)
        # EI on the model's standardised scale needs best_f on the same scale as y
        acq = LogExpectedImprovement(model, best_f=best)
        cand = torch.tensor(self._candidates, dtype=torch.float64)
        with torch.no_grad():
            log_ei = acq(cand[:, None, :]).numpy()
        here = np.asarray(ep.dwells[-1].center)
        seconds = np.array(
            [self.travel_s(here, c) for c in self._from_unit(self._candidates)]
        ) + self.settle_s + self.dwell_s  # fmt: skip
        score = log_ei - np.log(seconds)
        k = int(np.argmax(score))
        ep.extra.setdefault("log_ei_per_s", []).append(float(score[k]))
        return self._from_unit(self._candidates[k])

    def final_center(self, ep: DwellEpisode) -> NDArray[np.float64]:
        import torch

        with one_thread():
            model = self._model(ep)
            cand = torch.tensor(self._candidates, dtype=torch.float64)
            with torch.no_grad():
                mean = model.posterior(cand).mean.numpy().ravel()  # of -N_EMG
        return self.action_map.project(self._from_unit(self._candidates[int(np.argmax(mean))]))
