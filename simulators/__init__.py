"""Proxy character, rigid-body priors and dynamics models (installed as ``osdbench.simulators``).

Dynamics models register themselves in :data:`osdbench.registry.DYNAMICS` when this package is imported.
"""

from osdbench.registry import import_submodules

import_submodules(__name__)
