"""osdbench: physics-based human motion capture benchmarks (OSDCap ablations), pluggable and measurable."""

__version__ = "0.1.0"
