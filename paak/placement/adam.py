"""Adam for the refinement's few parameters, in numpy (float32).

The same update as ``torch.optim.Adam`` with its defaults (``tests/test_placement.py`` checks them against each
other), on arrays updated in place, from gradients the caller works out (``objective.energy_and_gradient``).
"""

from __future__ import annotations

import numpy as np


class Adam:
    """Kingma and Ba's Adam with torch's defaults (betas 0.9 and 0.999, eps 1e-8, no weight decay)."""

    def __init__(self, parameters: list[np.ndarray], lr: float, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8) -> None:
        self.parameters, self.lr, self.betas, self.eps = parameters, lr, betas, eps
        self.first = [np.zeros_like(p) for p in parameters]
        self.second = [np.zeros_like(p) for p in parameters]
        self.steps = 0

    def select(self, rows: np.ndarray) -> None:
        """Go on with these rows (first dimension) of every parameter only, with their moments."""
        self.parameters = [p[rows] for p in self.parameters]
        self.first = [m[rows] for m in self.first]
        self.second = [m[rows] for m in self.second]

    def step(self, gradients: list[np.ndarray]) -> None:
        """One update of the parameters, in place, from their gradients (in the parameters' order)."""
        self.steps += 1
        beta1, beta2 = self.betas
        correction1, correction2 = 1 - beta1**self.steps, 1 - beta2**self.steps
        for parameter, first, second, gradient in zip(self.parameters, self.first, self.second, gradients,
                                                      strict=True):
            first *= beta1
            first += (1 - beta1) * gradient
            second *= beta2
            second += (1 - beta2) * gradient * gradient
            denominator = np.sqrt(second / correction2) + self.eps
            parameter += -self.lr / correction1 * first / denominator
