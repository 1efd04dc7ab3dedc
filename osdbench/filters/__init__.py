"""Filter components (installed as ``osdbench.filters``); each module registers in ``FILTERS``."""

from osdbench.plumbing.registry import import_submodules

import_submodules(__name__)
