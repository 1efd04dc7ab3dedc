"""``savgol``: Savitzky-Golay smoothing of the observation (``scipy.signal.savgol_filter``), offline.

A least-squares polynomial of degree ``order`` is fitted over a centred window of ``window`` frames
(odd) at every frame: polynomials up to that degree pass unchanged, so it smooths jitter with less
flattening of peaks than a Gaussian of similar width. Edges use scipy's ``mode="interp"`` (the polynomial
fitted to the first / last window); sequences shorter than the window use ``mode="nearest"``.
"""

from __future__ import annotations

from scipy.signal import savgol_filter

from osdbench.plumbing.registry import FILTERS

from .smoothing import _Smoother


@FILTERS.register("savgol")
class SavitzkyGolayFilter(_Smoother):
    name = "savgol"

    def __init__(self, window: int, order: int):
        super().__init__()
        self.window, self.order = int(window), int(order)

    def _smooth(self, x):
        mode = "interp" if x.shape[1] >= self.window else "nearest"
        return savgol_filter(x, self.window, self.order, axis=1, mode=mode)
