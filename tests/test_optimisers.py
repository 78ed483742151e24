"""The optimisers' update without torch's compiler import: the same numbers as ``optimiser.step()``."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch
from torch import nn

from dtla.training.optimisers import adam, adamw, step


def model_at_start() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(5, 7), nn.Tanh(), nn.Linear(7, 3))


def trained(make, use_step: bool) -> list[torch.Tensor]:
    model = model_at_start()
    optimiser = make(model)
    for i in range(4):
        x = torch.randn(16, 5, generator=torch.Generator().manual_seed(i))
        loss = model(x).square().mean()
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        step(optimiser) if use_step else optimiser.step()
    return [p.detach().clone() for p in model.parameters()]


@pytest.mark.parametrize("make", [lambda m: adam(m.parameters(), 1e-2, eps=1e-5), lambda m: adamw(m, 1e-2, 0.1)],
                         ids=["adam", "fused-adamw"])
def test_step_gives_the_parameters_of_optimiser_step(make):
    ours, torchs = trained(make, True), trained(make, False)
    assert all(torch.equal(a, b) for a, b in zip(ours, torchs))
    assert not any(torch.equal(a, b) for a, b in zip(ours, model_at_start().parameters()))  # they moved


def test_step_runs_registered_hooks_through_torch():
    parameter = nn.Parameter(torch.ones(2))
    optimiser = adam([parameter], 0.5)
    calls = []
    optimiser.register_step_post_hook(lambda *args: calls.append(1))
    parameter.grad = torch.ones(2)
    step(optimiser)
    assert calls == [1] and parameter.detach().tolist() == pytest.approx([0.5, 0.5])  # Adam: 1 - lr * sign(g)


def test_training_imports_no_compiler():
    code = ("import sys, torch\n"
            "from dtla.training.optimisers import adam, adamw, step\n"
            "model = torch.nn.Linear(3, 2)\n"
            "for optimiser in (adam(model.parameters(), 1e-3), adamw(model, 1e-3, 0.0)):\n"
            "    model(torch.ones(4, 3)).sum().backward()\n"
            "    torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)\n"
            "    step(optimiser)\n"
            "    optimiser.zero_grad(set_to_none=True)\n"
            "    optimiser.state_dict()\n"
            "assert 'torch._dynamo' not in sys.modules, 'torch._dynamo was imported'\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
