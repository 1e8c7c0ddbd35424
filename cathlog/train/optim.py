"""Adam with one update for all of a network's moments, bit for bit torch's own.

A SAC gradient step on [64, 64] networks spends a fifth of its CPU in ``Adam.step``: torch's
CPU default (the single-tensor loop) runs ~10 small operations per parameter tensor, each a
few microseconds of dispatch for a few thousand floats. :class:`FlatAdam` keeps a parameter
group's moments in one flat buffer (the per-parameter state being views into it) and runs the
moment updates and the denominator as single operations over the buffer; each parameter then
takes its own ``addcdiv_``, as in torch, and every parameter's ``step`` is one shared tensor.

Bit-identity with ``torch.optim.Adam`` (foreach and fused off, the CPU default) holds because
every operation is elementwise, with the same scalar operands, in the same order, and each
element takes the same code path as it would in its own tensor: ATen's CPU loops run whole
blocks of ``2 * Vec::size()`` elements (16 to 64 floats) and a scalar tail, whose rounding can
differ (``lerp`` fuses a multiply-add in its vector form only). The buffer holds float32 CPU
tensors of a multiple of 64 elements (no tail of their own, none in the buffer), then small
ones (an output layer's bias) while together they are fewer than 16 elements: alone and in the
buffer's tail they take the scalar path. Any other tensor takes torch's
per-tensor operations one by one. The buffer is updated on one thread (or below ATen's grain,
where a loop is not split): a split would add tails. ``tests/train/test_optim.py`` checks it
against ``torch.optim.Adam`` bit for bit.

Anything else takes torch's own ``Adam.step``: a closure, amsgrad, weight decay, maximize,
foreach, fused, capturable, differentiable, a tensor learning rate or betas, a parameter
without a gradient this step (the moments, views, are updated in place), or parameters that
stepped different numbers of times. After such a step, or a ``load_state_dict``, the buffer is
rebuilt from the state at the next step. ``state_dict`` returns copies, so a checkpoint holds
each tensor in a storage of its own, as torch's Adam writes it.
"""

from __future__ import annotations

from typing import Any

import torch

# elements per tensor that no CPU vector loop leaves a tail in (2 x 32 floats and below)
_ALIGN = 64
# fewer elements than any CPU vector loop takes at once (2 x 8 floats): all in the scalar tail
_TAIL = 16
# ATen splits an elementwise loop across threads above this many elements (GRAIN_SIZE)
_GRAIN = 32768


class FlatAdam(torch.optim.Adam):
    """``torch.optim.Adam`` whose CPU step updates a group's large moments in one operation."""

    def __init__(self, params: Any, **kwargs: Any):
        super().__init__(params, **kwargs)
        self._flat: list[_FlatGroup | None] | None = None

    @classmethod
    def like(cls, optimizer: torch.optim.Adam) -> FlatAdam:
        """A FlatAdam over ``optimizer``'s parameter groups and settings (before any step)."""
        if optimizer.state:
            raise ValueError("FlatAdam.like takes an optimizer that has not stepped yet")
        groups = [dict(g) for g in optimizer.param_groups]
        return cls(groups, **optimizer.defaults)

    # --- stepping -------------------------------------------------------------------------
    def step(self, closure=None):  # type: ignore[override]
        if closure is None and self._can_flatten():
            flat = self._flat if self._flat is not None else self._build()
            if (
                flat is not None
                and len(flat) == len(self.param_groups)  # no group added since
                and all(
                    f is not None and f.valid(g)
                    for g, f in zip(self.param_groups, flat, strict=True)
                )
            ):
                with torch.no_grad():
                    for group, f in zip(self.param_groups, flat, strict=True):
                        f.step(group)  # type: ignore[union-attr]
                return None
        self._drop_buffers()  # the state moves on outside the buffers: rebuild next time
        return super().step(closure)

    def zero_grad(self, set_to_none: bool = True) -> None:
        """As torch's, without its per-call profiling and grouping for ``set_to_none``."""
        if not set_to_none:
            super().zero_grad(set_to_none)
            return
        for group in self.param_groups:
            for p in group["params"]:
                p.grad = None

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self._drop_buffers()
        super().load_state_dict(state_dict)

    def _drop_buffers(self) -> None:
        for f in self._flat or ():
            if f is not None:
                f.unshare()
        self._flat = None

    def state_dict(self) -> dict[str, Any]:
        out = super().state_dict()
        out["state"] = {
            k: {n: v.clone() if isinstance(v, torch.Tensor) else v for n, v in s.items()}
            for k, s in out["state"].items()
        }
        return out

    def _can_flatten(self) -> bool:
        for g in self.param_groups:
            if (
                g["amsgrad"]
                or g["weight_decay"] != 0
                or g["maximize"]
                or g["foreach"]
                or g["fused"]
                or g["capturable"]
                or g["differentiable"]
                or isinstance(g["lr"], torch.Tensor)
                or isinstance(g["betas"][0], torch.Tensor)
                or isinstance(g["betas"][1], torch.Tensor)
            ):
                return False
        return True

    def _build(self) -> list[_FlatGroup | None] | None:
        """Flat buffers from the current state; None where a group cannot have them yet."""
        groups = [_FlatGroup.build(self, g) for g in self.param_groups]
        if any(f is None for f in groups):
            for f in groups:
                if f is not None:
                    f.unshare()
            return None
        self._flat = groups
        return groups


def _is_large(p: torch.Tensor) -> bool:
    return p.numel() % _ALIGN == 0


def _joins_buffer(p: torch.Tensor) -> bool:
    return (
        p.dtype == torch.float32
        and p.device.type == "cpu"
        and p.layout == torch.strided
        and p.is_contiguous()
        and not torch.is_complex(p)
    )


class _FlatGroup:
    """One parameter group's moments in flat buffers.

    The buffer holds the group's large tensors (a multiple of ``_ALIGN`` elements each), then
    small ones while they add up to fewer than ``_TAIL`` elements: those fall in the buffer's
    scalar tail as they fill their own tensors' (a vector loop takes 16 or more at once).
    The other tensors take torch's per-tensor operations (``rest``). Every parameter's
    ``step`` is one shared tensor while the buffers live (torch's path gets its own back)."""

    def __init__(self, state: dict, params: list[torch.Tensor]):
        self.state = state  # the optimizer's per-parameter state
        self.params = params  # the group's parameter list, to notice a change
        large = [p for p in params if _joins_buffer(p) and _is_large(p)]
        small, tail = [], 0
        for p in params:
            if _joins_buffer(p) and not _is_large(p) and tail + p.numel() < _TAIL:
                small.append(p)
                tail += p.numel()
        flat = [*large, *small]
        if sum(p.numel() for p in flat) >= _GRAIN and torch.get_num_threads() > 1:
            flat = []
        self.flat = flat
        self.rest = [p for p in params if not any(p is q for q in flat)]
        total = sum(p.numel() for p in flat)
        with torch.no_grad():
            self.exp_avg = torch.cat([state[p]["exp_avg"].reshape(-1) for p in flat] or [_E])
            self.exp_avg_sq = torch.cat([state[p]["exp_avg_sq"].reshape(-1) for p in flat] or [_E])
        self.grad = torch.empty(total)
        self.denom = torch.empty(total)
        self.views: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
        offset = 0
        for p in flat:
            n = p.numel()
            a = self.exp_avg[offset : offset + n].view_as(p)
            b = self.exp_avg_sq[offset : offset + n].view_as(p)
            state[p]["exp_avg"], state[p]["exp_avg_sq"] = a, b
            self.views.append((a, b, self.denom[offset : offset + n].view_as(p)))
            offset += n
        self.step_t = state[params[0]]["step"]
        for p in params:
            state[p]["step"] = self.step_t

    @classmethod
    def build(cls, opt: FlatAdam, group: dict[str, Any]) -> _FlatGroup | None:
        params = list(group["params"])
        states = [opt.state.get(p) for p in params]
        if not params or any(not s for s in states):
            return None  # not stepped yet: torch's first step initialises the state
        if any(torch.is_complex(p) or p.device.type != "cpu" for p in params):
            return None  # torch's own step (on a GPU its default is foreach)
        if len({float(s["step"]) for s in states}) != 1:  # type: ignore[index]
            return None  # parameters stepped different numbers of times
        return cls(opt.state, params)

    def unshare(self) -> None:
        """Every parameter its own ``step`` tensor again (before torch's step)."""
        for p in self.params:
            s = self.state.get(p)
            if s is not None and s.get("step") is self.step_t:
                s["step"] = self.step_t.clone()

    def valid(self, group: dict[str, Any]) -> bool:
        """The group and its state are still the ones the buffers were built from, and every
        parameter has a gradient (torch would skip one without)."""
        params, state, step_t = group["params"], self.state, self.step_t
        if len(params) != len(self.params):
            return False
        for p, q in zip(params, self.params, strict=True):
            if p is not q or p.grad is None or p.grad.is_sparse or state[p]["step"] is not step_t:
                return False
        for p, (a, b, _d) in zip(self.flat, self.views, strict=True):
            s = state[p]
            if s["exp_avg"] is not a or s["exp_avg_sq"] is not b or p.grad.dtype != p.dtype:
                return False
        return True

    def step(self, group: dict[str, Any]) -> None:
        """torch 2.11's ``_single_tensor_adam`` (no amsgrad, weight decay, maximize,
        capturable or differentiable), the buffer's moments as one tensor."""
        beta1, beta2 = group["betas"]
        lr, eps = group["lr"], group["eps"]
        self.step_t += 1
        step = self.step_t.item()
        bias_correction1 = 1 - beta1**step
        bias_correction2 = 1 - beta2**step
        step_size = lr / bias_correction1
        bias_correction2_sqrt = bias_correction2**0.5
        if self.flat:
            grad = torch.cat([p.grad.reshape(-1) for p in self.flat], out=self.grad)
            self.exp_avg.lerp_(grad, 1 - beta1)
            self.exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            torch.sqrt(self.exp_avg_sq, out=self.denom).div_(bias_correction2_sqrt).add_(eps)
            for p, (a, _b, d) in zip(self.flat, self.views, strict=True):
                p.addcdiv_(a, d, value=-step_size)
        for p in self.rest:
            state = self.state[p]
            grad, exp_avg, exp_avg_sq = p.grad, state["exp_avg"], state["exp_avg_sq"]
            exp_avg.lerp_(grad, 1 - beta1)
            exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            denom = (exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(eps)
            p.addcdiv_(exp_avg, denom, value=-step_size)


_E = torch.empty(0)
