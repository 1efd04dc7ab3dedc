"""``RolloutLinear``: an ``nn.Linear`` for layers applied at every frame of a rollout, with the weight
gradient summed over the frames in one matrix product at the end of the backward pass.

Plain autograd computes a linear layer's weight gradient once per application: for a (B, in) -> (B, out)
layer used at T frames that is T freshly allocated (out, in) products ``dY_t^T X_t`` and T additions
into ``weight.grad``; for the 67 x 67 Kalman-gain head, the inertia-bias head and the mass-matrix input
of the paper-size OSDNet that memory traffic dominates the backward pass. Here the backward of each
application only returns ``dX = dY W`` and records ``(X_t, dY_t)``; when the backward pass finishes
(``queue_callback`` on autograd's engine) the layer adds every ``dY_t^T X_t`` in place into
``weight.grad`` (``addmm_``, one buffer) and the summed ``dY_t`` into ``bias.grad``.

The result is the same gradient (up to float summation order; tested against ``nn.Linear`` in
``tests/test_rollout_linear.py``). Outside autograd, under ``torch.compile``, for small layers or when
the weight is frozen it is exactly ``nn.Linear``.

Limits: one backward pass at a time through a given layer (no concurrent or double backward); the
gradient appears in ``.grad`` when ``backward()`` returns, so per-parameter gradient hooks do not see it.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


class _GradientTape:
    """The (X_t, dY_t) pairs of one layer during one backward pass."""

    def __init__(self, layer: RolloutLinear):
        self.layer = layer
        self.inputs: list[torch.Tensor] = []
        self.output_grads: list[torch.Tensor] = []
        self.queued = False

    def record(self, x: torch.Tensor, dy: torch.Tensor) -> None:
        self.inputs.append(x.reshape(-1, x.shape[-1]))
        self.output_grads.append(dy.reshape(-1, dy.shape[-1]))
        if not self.queued:
            torch.autograd.Variable._execution_engine.queue_callback(self.flush)
            self.queued = True

    def flush(self) -> None:
        xs, dys = self.inputs, self.output_grads
        self.inputs, self.output_grads, self.queued = [], [], False
        weight, bias = self.layer.weight, self.layer.bias
        grad = weight.grad if weight.grad is not None else torch.zeros_like(weight)
        for x, dy in zip(xs, dys):  # in place into one buffer: no per-frame (out, in) tensors, no extra adds
            grad.addmm_(dy.T.to(grad.dtype), x.to(grad.dtype))
        weight.grad = grad
        if bias is not None and bias.requires_grad:
            g_bias = torch.stack([dy.sum(0) for dy in dys]).sum(0).to(bias.dtype)
            bias.grad = g_bias if bias.grad is None else bias.grad.add_(g_bias)


class _DeferredWeightGradLinear(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, tail, weight, bias, tape):
        full = x if tail is None else torch.cat([x, tail], -1)
        ctx.save_for_backward(full, weight)
        ctx.tape, ctx.n_x = tape, x.shape[-1]
        return F.linear(full, weight, bias)

    @staticmethod
    def backward(ctx, dy):
        full, weight = ctx.saved_tensors
        ctx.tape.record(full, dy)
        dx = dy @ weight[:, : ctx.n_x] if ctx.needs_input_grad[0] else None
        return dx, None, None, None, None


class RolloutLinear(nn.Linear):
    """``nn.Linear`` (same parameters, same state-dict keys) with the deferred weight gradient above.

    ``layer(x)`` or ``layer(x, constant_tail)``: x (..., n) and an optional tail (..., in_features - n)
    that needs no gradient (e.g. the detached mass matrix), applied as ``linear(cat([x, tail]))`` but
    without computing the input gradient of the tail. -> (..., out_features). Layers with fewer than
    ``min_deferred_size`` weights use plain autograd (for them the per-frame bookkeeping costs more than
    the products it saves).
    """

    min_deferred_size = 1 << 18

    def __init__(self, in_features: int, out_features: int, bias: bool = True, device=None, dtype=None):
        super().__init__(in_features, out_features, bias=bias, device=device, dtype=dtype)
        self._tape = _GradientTape(self)

    def forward(self, x: torch.Tensor, constant_tail: torch.Tensor | None = None) -> torch.Tensor:
        if (self.weight.numel() < self.min_deferred_size or not torch.is_grad_enabled()
                or not self.weight.requires_grad or torch.compiler.is_compiling()):
            full = x if constant_tail is None else torch.cat([x, constant_tail.detach()], -1)
            return F.linear(full, self.weight, self.bias)
        tail = None if constant_tail is None else constant_tail.detach()
        return _DeferredWeightGradLinear.apply(x, tail, self.weight, self.bias, self._tape)
