"""Filter components (installed as ``osdbench.filters``); each module registers in ``FILTERS``."""

from osdbench.registry import import_submodules

import_submodules(__name__)
