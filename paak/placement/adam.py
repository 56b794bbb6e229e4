"""Adam for the refinement's few tensors.

``torch.optim.Adam`` would do, but its first construction in a process imports ``torch._dynamo`` (and sympy):
about 1 s on this machine, most of it holding the GIL, so it delayed every command-line placement and froze
the application's GUI thread while its worker started refining.
"""

from __future__ import annotations

import torch


class Adam:
    """Kingma and Ba's Adam with torch's defaults (betas 0.9 and 0.999, eps 1e-8, no weight decay)."""

    def __init__(self, parameters: list[torch.Tensor], lr: float, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8) -> None:
        self.parameters, self.lr, self.betas, self.eps = parameters, lr, betas, eps
        self.first = [torch.zeros_like(p) for p in parameters]
        self.second = [torch.zeros_like(p) for p in parameters]
        self.steps = 0

    def select(self, rows: torch.Tensor) -> None:
        """Go on with these rows (first dimension) of every parameter only, with their moments."""
        self.parameters = [p.detach()[rows].requires_grad_(True) for p in self.parameters]
        self.first = [m[rows] for m in self.first]
        self.second = [m[rows] for m in self.second]

    def zero_grad(self) -> None:
        for parameter in self.parameters:
            parameter.grad = None

    @torch.no_grad()
    def step(self) -> None:
        """One update from the gradients in ``.grad``."""
        self.steps += 1
        beta1, beta2 = self.betas
        correction1, correction2 = 1 - beta1**self.steps, 1 - beta2**self.steps
        for parameter, first, second in zip(self.parameters, self.first, self.second, strict=True):
            gradient = parameter.grad
            assert gradient is not None, "step() without a backward pass"
            first.mul_(beta1).add_(gradient, alpha=1 - beta1)
            second.mul_(beta2).addcmul_(gradient, gradient, value=1 - beta2)
            denominator = (second / correction2).sqrt_().add_(self.eps)
            parameter.addcdiv_(first, denominator, value=-self.lr / correction1)
