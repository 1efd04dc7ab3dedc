"""Plumbing every layer may use: registries, config composition and its schema, atomic outputs, progress."""
