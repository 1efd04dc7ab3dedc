"""Linear layers that read or write a symmetric n x n matrix, folded onto its upper triangle for inference.

The mass matrix M (66 x 66) enters OSDNet's first layer and the gain GRU's input as vec(M) (4356 values);
the inertia-bias head outputs a 66 x 66 ``base`` that is used only through ``base + base^T``. With S
symmetric, ``W vec(S) = W_u s_u`` where s_u holds the n (n + 1) / 2 upper-triangle entries and W_u sums each
pair of columns (i, j), (j, i) (the diagonal's column once); and the upper triangle of ``base + base^T``
is ``(W[ij] + W[ji]) e + b[ij] + b[ji]``. Both are exact identities (up to float rounding order) that
halve the weight bytes a batch-1 step streams (the paper-size network: 36 MB -> 26 MB). The first is
:class:`SymmetricTail`; the second is applied inside OSDNet's stacked heads (``osdbench/speed/fused_heads.py``).

Used only outside autograd (``torch.is_grad_enabled()`` false: the online tracker, evaluation): training
keeps the layers' own parameters and gradients. The folded weights are cached per layer and rebuilt
when the parameters change (their version counter) or move. Inside torch.compile the cache is only read
(version counters are not traceable): :func:`refresh` brings every cache of a module up to date, eagerly,
before a compiled step (``OSDSystem.step`` does); a cache never filled there leaves the layer unfolded.
"""

from __future__ import annotations

import weakref

import torch
from torch.nn import functional as F

_INDICES: dict = {}
#: module -> its (fold, layer) pairs, listed once (walking the module tree cost ~60 us a compiled step)
_PAIRS: "weakref.WeakKeyDictionary[torch.nn.Module, list]" = weakref.WeakKeyDictionary()


def triangle_indices(n: int, device=None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(upper, lower, full) long tensors for an n x n matrix in row-major vec order: ``upper[k]`` = i n + j
    and ``lower[k]`` = j n + i for the k-th pair i <= j; ``full`` (n^2,) maps every entry to its pair k."""
    key = (n, str(device))
    if key not in _INDICES:
        _INDICES[key] = _triangle_indices(n, device)
    return _INDICES[key]


def _triangle_indices(n: int, device):
    with torch.inference_mode(False):  # ordinary tensors even when first asked for in inference mode
        i, j = torch.triu_indices(n, n)
        full = torch.empty(n * n, dtype=torch.long)
        k = torch.arange(i.numel())
        full[i * n + j] = k
        full[j * n + i] = k
        return tuple(t.to(device) for t in (i * n + j, j * n + i, full))


def fold_input_columns(weight: torch.Tensor, n: int) -> torch.Tensor:
    """weight (out, n^2) acting on vec(S) -> (out, n (n + 1) / 2) acting on S's upper triangle."""
    upper, lower, _ = triangle_indices(n, weight.device)
    off_diagonal = (upper != lower).to(weight.dtype)
    return weight[:, upper] + weight[:, lower] * off_diagonal


def fold_symmetrised_rows(weight: torch.Tensor, bias: torch.Tensor | None, n: int):
    """A layer (n^2 outputs, row-major base) used as ``base + base^T`` -> the weight (n (n + 1) / 2, in) and
    bias of that sum's upper triangle."""
    upper, lower, _ = triangle_indices(n, weight.device)
    return weight[upper] + weight[lower], None if bias is None else bias[upper] + bias[lower]


def upper_triangle(s: torch.Tensor) -> torch.Tensor:
    """(..., n, n) symmetric -> (..., n (n + 1) / 2) upper-triangle entries in :func:`triangle_indices` order."""
    n = s.shape[-1]
    return s.flatten(-2).index_select(-1, triangle_indices(n, s.device)[0])


def symmetric_from_upper(u: torch.Tensor, n: int) -> torch.Tensor:
    """(..., n (n + 1) / 2) -> the symmetric (..., n, n) matrix."""
    return u.index_select(-1, triangle_indices(n, u.device)[2]).unflatten(-1, (n, n))


class ParameterCache:
    """Inference tensors derived from a module's parameters (``build(module) -> value``), rebuilt when any
    of them changes (its version counter, storage, dtype or device). ``params(module)``: the parameters
    the value reads (default: all of the module's). Built outside inference mode and autograd, so the
    value is an ordinary tensor whichever mode asked for it first."""

    def __init__(self, build, params=None):
        self.build = build
        self.params = params or (lambda module: list(module.parameters()))
        self._listed = (None, ())  # (id(module), its parameters): listed once (the walk cost ~20 us a step)
        self.key = None
        self.value = None

    def refresh(self, module: torch.nn.Module):
        if self._listed[0] != id(module):
            self._listed = (id(module), tuple(self.params(module)))
        key = tuple((p._version, p.data_ptr(), p.dtype, p.device) for p in self._listed[1])
        if key != self.key:
            with torch.inference_mode(False), torch.no_grad():
                self.value = self.build(module)
            self.key = key

    def get(self, module: torch.nn.Module):
        if not torch.compiler.is_compiling():
            self.refresh(module)
        return self.value


class SymmetricTail:
    """Inference path of a linear layer whose input is ``[x (n_x), vec(S) (n^2)]`` with S symmetric."""

    def __init__(self, n: int):
        self.n = n

        def build(layer):
            w = layer.weight
            n_x = w.shape[1] - n * n
            b = None if layer.bias is None else layer.bias.detach()
            return torch.cat([w[:, :n_x], fold_input_columns(w[:, n_x:], n)], 1).contiguous(), b

        self._cache = ParameterCache(build)

    def __call__(self, layer, x: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        """x (B, n_x), s (B, n, n) -> (B, out), equal to ``layer(cat([x, vec(s)]))``."""
        w, b = self._cache.get(layer)
        return F.linear(torch.cat([x, upper_triangle(s).to(x.dtype)], -1), w, b)


def folding(fold) -> bool:
    """Whether a layer takes its folded path (``fold``: its :class:`SymmetricTail`, or a module's
    :class:`~osdbench.speed.fused_heads.FusedHeads`, each holding a :class:`ParameterCache` as ``_cache``): outside
    autograd; outside torch.compile always (the cache is built on demand), inside once :func:`refresh`
    filled it."""
    return not torch.is_grad_enabled() and (not torch.compiler.is_compiling() or fold._cache.value is not None)


def refresh(module: torch.nn.Module) -> None:
    """Bring the folded weights of every layer of ``module`` that has them up to date (eager; cheap when
    nothing changed: one key comparison per layer). Modules list their folds in ``symmetric_folds()``; the
    list is gathered once per module (a module's layers are not replaced after construction)."""
    pairs = _PAIRS.get(module)
    if pairs is None:
        pairs = _PAIRS[module] = [pair for m in module.modules()
                                  for pair in getattr(m, "symmetric_folds", lambda: ())()]
    for fold, layer in pairs:
        fold._cache.refresh(layer)


def weight_bytes(n_in: int, n_out: int, tail: int = 0, symmetrised_out: int = 0, itemsize: int = 4) -> int:
    """Bytes of weight + bias the folded inference path reads for a layer (n_in -> n_out), ``tail`` = n of
    a symmetric n x n input block, ``symmetrised_out`` = n of a symmetrised n x n output."""
    if tail:
        n_in = n_in - tail * tail + tail * (tail + 1) // 2
    if symmetrised_out:
        n_out = symmetrised_out * (symmetrised_out + 1) // 2
    return itemsize * (n_in * n_out + n_out)
