"""``none``: the observation as it is."""

from osdbench.plumbing.registry import FILTERS

from .base import Filter


@FILTERS.register("none")
class NoFilter(Filter):
    name = "none"

    def __init__(self):
        super().__init__()
