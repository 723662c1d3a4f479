# `pip install pre-commit && pre-commit install` once; then each commit is formatted and
# linted with the ruff that pyproject.toml configures.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff-format
      - id: ruff
        args: [--fix]
