"""Query-partner sampling, Eq. query_policy_sampling: p_x proportional to exp(alpha * D(G(pi_x), G(pi_i))).

The paper's denominator sums over j; we normalise over the candidates pi_x, which is what makes p a
distribution. With the paper's alpha = 1e-3 and D in [0, 1] the weights differ by at most 0.1 %, i.e. sampling
is practically uniform; the loop's default is 5
(``ExperimentConfig.alpha`` says why).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class QuerySampler:
    def __init__(self, alpha: float = 1e-3) -> None:
        self.alpha = alpha

    def probabilities(self, discriminability: np.ndarray) -> np.ndarray:
        z = self.alpha * np.asarray(discriminability, dtype=np.float64)
        w = np.exp(z - z.max())
        return w / w.sum()

    def sample(
        self,
        candidates: Sequence[str],
        discriminability: np.ndarray,
        n: int,
        rng: np.random.Generator,
        partner_of: str,
        taken: set[frozenset[str]],
    ) -> list[str]:
        """Up to ``n`` distinct partners for ``partner_of``, none forming a pair already in ``taken``."""
        keep = [k for k, c in enumerate(candidates) if frozenset((c, partner_of)) not in taken and c != partner_of]
        if not keep:
            return []
        p = self.probabilities(np.asarray(discriminability)[keep])
        picks = rng.choice(len(keep), size=min(n, len(keep)), replace=False, p=p)
        return [candidates[keep[k]] for k in picks]
