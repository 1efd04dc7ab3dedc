"""Exact, faster forms of the method's layers (same outputs, fewer ops or bytes): in-place rollout weight
gradients, symmetric folds of the layers that read M, OSDNet's heads stacked for inference."""
