"""Training and evaluation of one ablation row: the Lightning module, the run folder, the evaluation pass."""
