"""Proxy character, rigid-body priors and dynamics models (installed as ``osdbench.simulators``).

Dynamics models register themselves in :data:`osdbench.plumbing.registry.DYNAMICS` when this package is imported.
"""

from osdbench.plumbing.registry import import_submodules

import_submodules(__name__)
