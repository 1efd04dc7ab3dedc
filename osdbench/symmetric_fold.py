"""Linear layers that read or write a symmetric n x n matrix, folded onto its upper triangle for inference.

The mass matrix M (66 x 66) enters OSDNet's first layer and the gain GRU's input as vec(M) (4356 values);
the inertia-bias head outputs a 66 x 66 ``base`` that is used only through ``base + base^T``. With S
symmetric, ``W vec(S) = W_u s_u`` where s_u holds the n (n + 1) / 2 upper-triangle entries and W_u sums each
pair of columns (i, j), (j, i) (the diagonal's column once); and the upper triangle of ``base + base^T``
is ``(W[ij] + W[ji]) e + b[ij] + b[ji]``. Both are exact identities (up to float rounding order) that
halve the weight bytes a batch-1 step streams (the paper-size network: 36 MB -> 26 MB).

Used only outside autograd (``torch.is_grad_enabled()`` false: the online tracker, evaluation): training
keeps the layers' own parameters and gradients. The folded weights are cached per layer and rebuilt
when the parameters change (their version counter) or move. Inside torch.compile the cache is only read
(version counters are not traceable): :func:`refresh` brings every cache of a module up to date, eagerly,
before a compiled step (``OSDSystem.step`` does); a cache never filled there leaves the layer unfolded.
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

_INDICES: dict = {}


def triangle_indices(n: int, device=None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(upper, lower, full) long tensors for an n x n matrix in row-major vec order: ``upper[k]`` = i n + j
    and ``lower[k]`` = j n + i for the k-th pair i <= j; ``full`` (n^2,) maps every entry to its pair k."""
    key = (n, str(device))
    if key not in _INDICES:
        i, j = torch.triu_indices(n, n)
        full = torch.empty(n * n, dtype=torch.long)
        k = torch.arange(i.numel())
        full[i * n + j] = k
        full[j * n + i] = k
        _INDICES[key] = tuple(t.to(device) for t in (i * n + j, j * n + i, full))
    return _INDICES[key]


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


class _Cache:
    """Folded (weight, bias) of one layer, rebuilt when its parameters change."""

    def __init__(self, build):
        self.build = build
        self.key = None
        self.value = None

    def refresh(self, layer):
        w, b = layer.weight, layer.bias
        key = (w._version, w.data_ptr(), w.dtype, w.device, None if b is None else (b._version, b.data_ptr()))
        if key != self.key:
            self.value = self.build(w.detach(), None if b is None else b.detach())
            self.key = key

    def get(self, layer):
        if not torch.compiler.is_compiling():
            self.refresh(layer)
        return self.value


class SymmetricTail:
    """Inference path of a linear layer whose input is ``[x (n_x), vec(S) (n^2)]`` with S symmetric."""

    def __init__(self, n: int):
        self.n = n

        def build(w, b):
            n_x = w.shape[1] - n * n
            return torch.cat([w[:, :n_x], fold_input_columns(w[:, n_x:], n)], 1).contiguous(), b

        self._cache = _Cache(build)

    def available(self) -> bool:
        """Outside torch.compile always (the cache is built on demand); inside, once :func:`refresh` filled it."""
        return not torch.compiler.is_compiling() or self._cache.value is not None

    def __call__(self, layer, x: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        """x (B, n_x), s (B, n, n) -> (B, out), equal to ``layer(cat([x, vec(s)]))``."""
        w, b = self._cache.get(layer)
        return F.linear(torch.cat([x, upper_triangle(s).to(x.dtype)], -1), w, b)


class SymmetrisedOutput:
    """Inference path of a linear layer with n^2 outputs used only as ``base + base^T``."""

    def __init__(self, n: int):
        self.n = n

        def build(w, b):
            w_u, b_u = fold_symmetrised_rows(w, b, n)
            return w_u.contiguous(), b_u

        self._cache = _Cache(build)

    def available(self) -> bool:
        return not torch.compiler.is_compiling() or self._cache.value is not None

    def __call__(self, layer, e: torch.Tensor) -> torch.Tensor:
        """e (B, in) -> base + base^T (B, n, n) for base = layer(e).view(B, n, n)."""
        w, b = self._cache.get(layer)
        return symmetric_from_upper(F.linear(e, w, b), self.n)


def folding(fold) -> bool:
    """Whether a layer takes its folded path (``fold``: its :class:`SymmetricTail` or
    :class:`SymmetrisedOutput`): outside autograd, and under torch.compile once refreshed."""
    return not torch.is_grad_enabled() and fold.available()


def refresh(module: torch.nn.Module) -> None:
    """Bring the folded weights of every layer of ``module`` that has them up to date (eager; cheap when
    nothing changed: one key comparison per layer). Modules list their folds in ``symmetric_folds()``."""
    for m in module.modules():
        for fold, layer in getattr(m, "symmetric_folds", lambda: ())():
            fold._cache.refresh(layer)


def weight_bytes(n_in: int, n_out: int, tail: int = 0, symmetrised_out: int = 0, itemsize: int = 4) -> int:
    """Bytes of weight + bias the folded inference path reads for a layer (n_in -> n_out), ``tail`` = n of
    a symmetric n x n input block, ``symmetrised_out`` = n of a symmetrised n x n output."""
    if tail:
        n_in = n_in - tail * tail + tail * (tail + 1) // 2
    if symmetrised_out:
        n_out = symmetrised_out * (symmetrised_out + 1) // 2
    return itemsize * (n_in * n_out + n_out)
