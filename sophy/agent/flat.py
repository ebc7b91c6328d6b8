"""A network's parameters as views of one buffer: one kernel for what was one per tensor.

The CPU preset's update is bound by its many small operations, not by its matmuls
(docs/speed.md): every optimiser step, gradient norm, clip, zeroing and Polyak average ran once
per parameter tensor, and in bf16 every forward cast each weight, bias and LayerNorm gain on its
own, and the backward cast each gradient back. :class:`FlatParams` lays a module's parameters out
as views of one float32 buffer (the master weights) with one gradient buffer beside it, and for
a low-precision forward a *shadow*: views of one bf16 copy of the buffer, which the forward
reads instead of casting. Then:

- the optimiser, the norm, the clip and the Polyak average are one call each, on
  :attr:`FlatParams.flat` (an ``nn.Parameter`` over the whole buffer);
- :meth:`FlatParams.refresh` casts the whole buffer to the shadow in one pass, after each change of
  the weights (an optimiser step, a Polyak average, a load);
- after the backward, :meth:`FlatParams.collect_grads` copies every leaf's gradient (cast from
  bf16 where the forward read the shadow) into the one float32 gradient buffer in one
  multi-tensor call. (Gradients preset as views of that buffer would cost a pass each: autograd
  then adds the new gradient to the old one instead of handing it over.)

The module keeps its parameters, its ``state_dict`` and its checkpoints as before (the views are
ordinary parameters whose storage happens to be shared).
"""

from __future__ import annotations

import torch
from torch import nn


class FlatParams:
    def __init__(self, module: nn.Module, low_dtype: torch.dtype | None = None):
        self.params = list(module.parameters())
        total = sum(p.numel() for p in self.params)
        data = torch.empty(total)
        self.grad = torch.zeros(total)
        self.low = torch.empty(total, dtype=low_dtype) if low_dtype is not None else None
        #: the module's parameters' low-precision views, by ``id`` of the parameter
        self.shadow: dict[int, torch.Tensor] = {}
        self._grad_views: list[torch.Tensor] = []
        offset = 0
        for p in self.params:
            n = p.numel()
            data[offset:offset + n].copy_(p.detach().reshape(-1))
            p.data = data[offset:offset + n].view_as(p)
            self._grad_views.append(self.grad[offset:offset + n].view_as(p))
            if self.low is not None:
                view = self.low[offset:offset + n].view_as(p)
                view.requires_grad_(p.requires_grad)  # a trained network's shadow takes the gradients
                self.shadow[id(p)] = view
            offset += n
        #: the leaves the backward may leave gradients on: the parameters (a float32 layer reads
        #: them, such as an output layer) and their shadow views (the low-precision layers)
        self._sources = self.params + list(self.shadow.values())
        self._pairs = [(p, self.shadow.get(id(p))) for p in self.params]  # each parameter, its shadow
        #: one parameter over the whole buffer, for the optimiser; its grad is the whole gradient
        self.flat = nn.Parameter(data, requires_grad=any(p.requires_grad for p in self.params))
        self.flat.grad = self.grad
        module.flat_params = self
        self.refresh()

    def refresh(self) -> None:
        """The shadow from the master weights (after any change of the weights)."""
        if self.low is not None:
            with torch.no_grad():
                self.low.copy_(self.flat)

    def zero_grad(self) -> None:
        """Before a backward: no gradient on any leaf, so autograd hands each its new gradient
        without a pass to add it to an old one."""
        for t in self._sources:
            t.grad = None

    def collect_grads(self) -> None:
        """After a backward: every leaf's gradient into the one float32 gradient buffer (one
        multi-tensor copy, which also casts a shadow's bf16 gradients); a leaf the loss did not
        reach gets 0."""
        grads = []
        for p, view in self._pairs:
            g, g_low = p.grad, None if view is None else view.grad
            if g is None:  # the usual case: one of the two carries it, and copy_ casts a bf16 one
                g = g_low if g_low is not None else torch.zeros_like(p)
            elif g_low is not None:
                g = g + g_low
            grads.append(g)
        torch._foreach_copy_(self._grad_views, grads)
        for t in self._sources:
            t.grad = None

    def view_of(self, p: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
        """``p`` in ``dtype`` for a forward: its shadow view (no cast), detached when ``p``
        takes no gradient; a cast where there is no shadow of that dtype."""
        view = self.shadow.get(id(p))
        if view is None or view.dtype != dtype:
            return p.to(dtype)
        return view if (p.requires_grad and view.requires_grad) else view.detach()


def low_view(module: nn.Module, p: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """``p`` (a parameter of ``module``) in ``dtype``: from the module's :class:`FlatParams`
    shadow when it has one, else cast."""
    if p.dtype == dtype:
        return p
    flat = getattr(module, "flat_params", None)
    return flat.view_of(p, dtype) if flat is not None else p.to(dtype)


def flatten_adam_state(saved: dict) -> dict:
    """An Adam ``state_dict`` with one state per parameter tensor (a checkpoint from before the
    flat buffers) as the state of the one flat parameter: the moments concatenated in parameter
    order (the order :class:`FlatParams` lays them out in). A flat one is returned as it is."""
    group = saved["param_groups"][0]
    if len(saved["param_groups"]) != 1 or len(group["params"]) == 1:
        return saved
    states = [saved["state"][i] for i in group["params"] if i in saved["state"]]
    flat_group = {**group, "params": [0]}
    if len(states) != len(group["params"]):  # never stepped: no moments to carry
        return {"state": {}, "param_groups": [flat_group]}
    state = {"step": torch.as_tensor(states[0]["step"]).clone()}
    for key in ("exp_avg", "exp_avg_sq"):
        state[key] = torch.cat([s[key].reshape(-1) for s in states])
    return {"state": {0: state}, "param_groups": [flat_group]}
