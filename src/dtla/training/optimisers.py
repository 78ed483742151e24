"""The optimisers of every training loop, without importing torch's compiler stack.

``torch.optim`` prepares each optimiser for ``torch.compile``: ``step`` imports ``torch._dynamo``
to mark graph breaks, and the other methods sit in ``torch._disable_dynamo`` wrappers whose first
call imports it too. The import takes ~2 s of a stage's ~5 s start-up (measured on the tiny
pipeline's stages: docs/performance.md), in every stage process, and nothing here compiles. So
:func:`step` runs the optimiser's own update the way its wrapper does when nothing compiles
(gradients off, no step hooks: none is ever registered here), and the optimisers made here hand
the ``torch._disable_dynamo`` wrappers the plain methods, which is what they call when nothing
compiles. The arithmetic is torch's; only the import is skipped. Should torch change these
wrappers, both fall back to torch's own path (slower to start, the same numbers).
"""

from __future__ import annotations

import inspect
from typing import Iterable

import torch
from torch import nn
from torch.optim import optimizer as torch_optimizer


def skip_compiler_import() -> None:
    """Give each ``torch._disable_dynamo`` wrapper of the optimisers' methods its plain method
    as the function to call (the wrapper imports the compiler only to make that function)."""
    wrapper_code = torch._disable_dynamo(lambda: None).__code__  # shared by every such wrapper
    for optimiser_class in (torch_optimizer.Optimizer, torch.optim.Adam, torch.optim.AdamW):
        for method in vars(optimiser_class).values():
            plain = getattr(method, "__wrapped__", None)
            if getattr(method, "__code__", None) is wrapper_code and plain is not None:
                if not hasattr(plain, "__dynamo_disable"):
                    plain.__dynamo_disable = plain


def adam(parameters: Iterable[nn.Parameter], learning_rate: float, eps: float = 1e-8) -> torch.optim.Adam:
    skip_compiler_import()
    return torch.optim.Adam(parameters, lr=learning_rate, eps=eps)


def adamw(model: nn.Module, learning_rate: float, weight_decay: float) -> torch.optim.AdamW:
    """AdamW, fused (one kernel for all parameters: on these small models the per-tensor
    loop of the default implementation costs more than the gradient)."""
    skip_compiler_import()
    return torch.optim.AdamW(model.parameters(), lr=learning_rate, weight_decay=weight_decay, fused=True)


def step(optimiser: torch.optim.Optimizer) -> None:
    """``optimiser.step()`` without the compiler import (see the module docstring)."""
    update = inspect.unwrap(type(optimiser).step)
    hooked = (optimiser._optimizer_step_pre_hooks or optimiser._optimizer_step_post_hooks
              or torch_optimizer._global_optimizer_pre_hooks or torch_optimizer._global_optimizer_post_hooks)
    if hooked or update is type(optimiser).step:
        optimiser.step()
        return
    with torch.set_grad_enabled(optimiser.defaults.get("differentiable", False)):
        update(optimiser)
