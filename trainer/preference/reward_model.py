"""R_H: the preference reward model, a function of per-step task features fitted to labels.

Its form is the paper's MLP, fitted by Bradley-Terry, or an ideal point (``form="ideal-point"``): minus a
weighted L1 distance from a learned target, the single-peaked utility of Coombs's unfolding model (Coombs 1964, A
Theory of Data), in the norm of the paper's d_pref, fitted with a learned indifference margin for ties
(``IdealPoint``). An MLP fitted on labels that are all ties near its peak can put the peak anywhere the ties leave
flat; the ideal point reads the same ties as "nearer each other than the annotator's threshold", which, with the
decided labels, locates the target.

Bradley-Terry compares trajectory returns; a return here is the mean of the per-step reward over the valid steps
(the sum divided by its length), which is the paper's sum at a fixed temperature and keeps trajectories that
fell early comparable. The paper trains R_H on y in {0, 1} only (Eq. proposed_preference_loss); with ``ties`` a
"can't decide" is fitted too: by the MLP as equal returns (target 0.5, B-Pref's equal labels), by the ideal point
through its margin.

The model is refitted from fresh weights after every reward update with a seed, so a resumed run reproduces an
uninterrupted one, and its per-step reward is standardised by its mean and spread over the whole normalised
feature box: R_H's Bradley-Terry scale is arbitrary, and without a fixed scale beta in r = (1-beta) R_H +
beta R_D would have no meaning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from trainer.features.tasks import Task
from trainer.preference.features import masked_mean, task_inputs


@dataclass(frozen=True)
class PreferenceRewardConfig:
    hidden_dims: tuple[int, ...] = (64, 64)
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    gradient_steps: int = 500
    batch_size: int = 128
    """Labelled pairs per gradient step (B-Pref's train batch)."""
    normaliser_points: int = 4096
    pseudo_label_threshold: float = 0.95
    """SURF's tau: an unlabelled pair whose predicted preference is at least this confident gets a pseudo-label."""
    pseudo_label_weight: float = 1.0
    """SURF's lambda_u."""
    crop_window: int = 5
    crop_range: int = 5
    """SURF's temporal cropping: each side is cut to a random window of T - 2*window +- range steps (counted in
    full steps, so divided by ``fit_stride`` among the fitted ones)."""
    ties: bool = False
    """Fit "can't decide" too, as y = 0.5."""
    form: str = "mlp"
    """"mlp" (the paper's) or "ideal-point" (module docstring)."""
    ideal_point_learning_rate: float = 1e-2
    """The ideal point's gradient steps refine the search's start (``IdealPoint.start_at``); the rate is the one
    its fit had before the search, when the target had to cross the box within 500 steps."""
    fit_stride: int = 4
    """Fitting sees every fit_stride-th step of each trajectory: the features move slowly along an episode, so a
    return over a quarter of the steps ranks trajectories as the full one does at a quarter of the cost
    (docs/benchmarks.md, R_H's fit on every 4th step); ``returns`` and ``step_reward`` still use every step."""


def mlp(inputs: int, hidden: tuple[int, ...], outputs: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(inputs, width), nn.ELU()]
        inputs = width
    layers.append(nn.Linear(inputs, outputs))
    return nn.Sequential(*layers)


class IdealPoint(nn.Module):
    """r(f) = -sum_k w_k |f_k - t_k| on normalised task features, weights w > 0 (softplus), and an indifference
    margin m >= 0 (softplus) that gives "can't decide" a meaning of its own.

    Ties follow the threshold model of paired comparisons (Glenn and David 1960, Biometrics 16(1)) in its logistic
    form, the ordered logit (McCullagh 1980, JRSS B 42(2)): with D = r(x) - r(i), P(x preferred) = sigmoid(D - m),
    P(i preferred) = sigmoid(-D - m) and a tie takes the rest. Bradley-Terry's y = 0.5 reads a tie as "equally far
    from the target", which a pair straddling f* at unequal distances, both within the annotator's threshold,
    contradicts; the margin reads it as "nearer to each other than the threshold", what Eq. d's annotator means,
    and learns that threshold from the labels (docs/results/README.md, the ideal-point R_H).

    The likelihood of an L1 distance is piecewise smooth with a local optimum in every cell the labels' features
    cut the box into, so the fit starts from a global search (``start_at``) and gradient steps only refine it."""

    SEARCH_POINTS = 10201
    """Targets the search tries: a 101 x 101 grid (0.01 apart) on a two-feature task, 10 a side on four."""
    SEARCH_SPREADS = (0.005, 0.02, 0.05)
    SEARCH_MARGINS = tuple(np.linspace(0.0, 0.5, 21))
    """The search's logistic spreads and margins, in d_pref units (0.2-0.4 are the paper's thresholds)."""

    def __init__(self, inputs: int) -> None:
        super().__init__()
        self.target = nn.Parameter(torch.full((inputs,), 0.5))
        self.raw_weights = nn.Parameter(torch.zeros(inputs))
        self.raw_margin = nn.Parameter(torch.zeros(()))

    @property
    def margin(self) -> torch.Tensor:
        return nn.functional.softplus(self.raw_margin)

    def indifference(self) -> float:
        """The margin as a gap in d_pref (the learned counterpart of the annotator's d_disc threshold): the
        margin over the mean weight times sqrt k, the reward gap per unit of d_pref at equal weights."""
        weights = nn.functional.softplus(self.raw_weights)
        return float(self.margin / (weights.mean() * np.sqrt(len(weights))))

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        weights = nn.functional.softplus(self.raw_weights)
        return -(weights * (inputs - self.target).abs()).sum(-1, keepdim=True)

    def nll(self, logits: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Mean negative log-likelihood of labels y in {0, 0.5, 1} given D = r(x) - r(i)."""
        return -label_log_likelihood(logits, self.margin, y).mean()

    def start_at(self, mean_x: torch.Tensor, mean_i: torch.Tensor, y: torch.Tensor) -> None:
        """Set target, weights and margin to the most likely on a grid, for pairs of mean features (P, k) x (P, k)
        labelled y: every grid target, one weight for all features and the margin, each spread and margin of the
        search (in d_pref units, so the weight is 1 / (spread sqrt k) and the margin margin / spread)."""
        k = mean_x.shape[-1]
        side = max(2, round(self.SEARCH_POINTS ** (1.0 / k)))
        axes = torch.meshgrid(*[torch.linspace(0.0, 1.0, side)] * k, indexing="ij")
        targets = torch.stack(axes, dim=-1).reshape(-1, k)
        scale = float(np.sqrt(k))
        gap = ((targets[:, None] - mean_i).abs().sum(-1) - (targets[:, None] - mean_x).abs().sum(-1)) / scale
        best = (-float("inf"), 0, 1.0, 0.0)
        for spread in self.SEARCH_SPREADS:
            for margin in self.SEARCH_MARGINS:
                log_p = label_log_likelihood(gap / spread, margin / spread, y).sum(-1)
                value, index = log_p.max(dim=0)
                if float(value) > best[0]:
                    best = (float(value), int(index), spread, float(margin))
        _, index, spread, margin = best
        with torch.no_grad():
            self.target.copy_(targets[index])
            self.raw_weights.fill_(_softplus_inverse(1.0 / (spread * scale)))
            self.raw_margin.fill_(_softplus_inverse(max(margin / spread, 1e-3)))


def label_log_likelihood(logits: torch.Tensor, margin: torch.Tensor | float, y: torch.Tensor) -> torch.Tensor:
    """log P(y) per pair under the threshold model, for D = r(x) - r(i) (..., P) and labels y (P,)."""
    x_wins = nn.functional.logsigmoid(logits - margin)
    i_wins = nn.functional.logsigmoid(-logits - margin)
    tie = (torch.sigmoid(logits + margin) - torch.sigmoid(logits - margin)).clamp_min(1e-12).log()
    return torch.where(y == 1.0, x_wins, torch.where(y == 0.0, i_wins, tie))


def _softplus_inverse(value: float) -> float:
    return float(value + np.log(-np.expm1(-value)))


REWARD_FORMS = ("mlp", "ideal-point")


@dataclass
class PreferencePairs:
    """Labelled trajectory pairs: features (P, T, N_FEATURES) of the x and i sides and y = P(x preferred over i)."""

    features_x: np.ndarray
    features_i: np.ndarray
    y: np.ndarray


class PreferenceRewardModel:
    def __init__(self, task: Task, seed: int, cfg: PreferenceRewardConfig | None = None) -> None:
        self.task = task
        self.cfg = cfg or PreferenceRewardConfig()
        if self.cfg.form not in REWARD_FORMS:
            raise ValueError(f"unknown R_H form {self.cfg.form!r}; choose one of: {', '.join(REWARD_FORMS)}")
        self.seed = seed
        generator = torch.Generator().manual_seed(seed)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            inputs = len(task.indices)
            self.net = IdealPoint(inputs) if self.cfg.form == "ideal-point" else mlp(inputs, self.cfg.hidden_dims, 1)
        self._generator = generator
        self.mean, self.std = 0.0, 1.0
        self._update_normaliser()

    def _raw(self, inputs: torch.Tensor) -> torch.Tensor:
        return self.net(inputs).squeeze(-1)

    def _update_normaliser(self) -> None:
        box = torch.rand(self.cfg.normaliser_points, len(self.task.indices), generator=self._generator)
        with torch.no_grad():
            values = self._raw(box)
        self.mean, self.std = float(values.mean()), max(float(values.std()), 1e-6)

    def _return(self, inputs: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """A trajectory's raw return: the MLP's mean step reward; the ideal point's reward of the mean features,
        f(pi) as d_pref reads it (a walking trunk bobs along its stride, and a mean of per-step distances would
        call a steadier trajectory nearer)."""
        if self.cfg.form == "ideal-point":
            return self._raw(masked_mean(inputs, valid))
        return masked_mean(self._raw(inputs), valid)

    def returns(self, features: np.ndarray) -> np.ndarray:
        """Standardised return of trajectories (..., T, N_FEATURES)."""
        inputs, valid = task_inputs(features, self.task)
        with torch.no_grad():
            return ((self._return(inputs, valid) - self.mean) / self.std).numpy()

    def step_reward(self, features: np.ndarray) -> np.ndarray:
        """Standardised per-step reward of (N, N_FEATURES) features; 0 (the box average) where one is unmeasured."""
        inputs, valid = task_inputs(features, self.task)
        with torch.no_grad():
            r = (self._raw(inputs) - self.mean) / self.std
        return torch.where(valid, r, 0.0).numpy().astype(np.float64)

    def _crop(self, valid: torch.Tensor) -> torch.Tensor:
        """A random contiguous window per row of the validity mask (SURF's temporal cropping)."""
        c = self.cfg
        n, length = valid.shape
        window, spread = max(1, c.crop_window // c.fit_stride), max(1, c.crop_range // c.fit_stride)
        size = torch.randint(
            length - 2 * window - spread,
            length - 2 * window + spread + 1,
            (n,),
            generator=self._generator,
        )
        size = size.clamp(1, length)
        start = (torch.rand(n, generator=self._generator) * (length - size + 1)).long()
        t = torch.arange(length)
        return valid & (t >= start[:, None]) & (t < (start + size)[:, None])

    def _logits(self, inputs_x, valid_x, inputs_i, valid_i, crop: bool) -> torch.Tensor:
        if crop:
            valid_x, valid_i = self._crop(valid_x), self._crop(valid_i)
        return self._return(inputs_x, valid_x) - self._return(inputs_i, valid_i)

    def fit(self, pairs: PreferencePairs, unlabelled: PreferencePairs | None = None, crop: bool = False) -> dict:
        """Fit on the decided labels (y in {0, 1}), and the ties too with ``cfg.ties``; the loop calls it on a
        freshly built model. Returns statistics.

        ``unlabelled`` pairs (SURF) get pseudo-labels where the model is confident; ``crop`` turns on SURF's
        temporal cropping for both kinds of pair.
        """
        c = self.cfg
        fitted = np.isin(pairs.y, (0.0, 0.5, 1.0) if c.ties else (0.0, 1.0))
        stats = {"pairs": int(fitted.sum()), "loss": None, "accuracy": None, "pseudo_labels": 0.0}
        if not fitted.any():
            return stats
        steps = slice(None, None, c.fit_stride)
        xi, xv = task_inputs(pairs.features_x[fitted][:, steps], self.task)
        ii, iv = task_inputs(pairs.features_i[fitted][:, steps], self.task)
        y = torch.as_tensor(pairs.y[fitted], dtype=torch.float32)
        if unlabelled is not None and len(unlabelled.y):
            ux, uxv = task_inputs(unlabelled.features_x[:, steps], self.task)
            ui, uiv = task_inputs(unlabelled.features_i[:, steps], self.task)
        if isinstance(self.net, IdealPoint):
            self.net.start_at(masked_mean(xi, xv), masked_mean(ii, iv), y)
        rate = c.ideal_point_learning_rate if c.form == "ideal-point" else c.learning_rate
        opt = torch.optim.AdamW(self.net.parameters(), lr=rate, weight_decay=c.weight_decay)
        bce = nn.BCEWithLogitsLoss()
        loss_of = self.net.nll if isinstance(self.net, IdealPoint) else bce
        pseudo_share = []
        for _ in range(c.gradient_steps):
            idx = torch.randint(len(y), (min(c.batch_size, len(y)),), generator=self._generator)
            loss = loss_of(self._logits(xi[idx], xv[idx], ii[idx], iv[idx], crop), y[idx])
            if unlabelled is not None and len(unlabelled.y):
                u = torch.randint(len(unlabelled.y), (c.batch_size,), generator=self._generator)
                with torch.no_grad():
                    p = torch.sigmoid(self._logits(ux[u], uxv[u], ui[u], uiv[u], crop=False))
                confident = (torch.maximum(p, 1 - p) >= c.pseudo_label_threshold).float()
                pseudo = (p >= 0.5).float()
                per_pair = nn.functional.binary_cross_entropy_with_logits(
                    self._logits(ux[u], uxv[u], ui[u], uiv[u], crop), pseudo, reduction="none"
                )
                loss = loss + c.pseudo_label_weight * (per_pair * confident).mean()
                pseudo_share.append(float(confident.mean()))
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            logits = self._logits(xi, xv, ii, iv, crop=False)
            stats["loss"] = float(loss_of(logits, y))
            firm = y != 0.5
            if firm.any():
                stats["accuracy"] = float(((logits[firm] > 0).float() == y[firm]).float().mean())
            if isinstance(self.net, IdealPoint):
                stats["indifference"] = self.net.indifference()
        stats["pseudo_labels"] = float(np.mean(pseudo_share)) if pseudo_share else 0.0
        self._update_normaliser()
        return stats
