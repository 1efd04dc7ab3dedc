# `pip install pre-commit && pre-commit install`: ruff (lint, import order) on every commit, as `.ci/run` checks
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (the one installed with the dev extras)
        entry: ruff check --force-exclude
        language: system
        types: [python]
