# pre-commit hooks: ruff (lint + format) and mypy, as in CI. Install with
#   pip install pre-commit && pre-commit install
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7  # the ruff of the project venv
    hooks:
      - id: ruff
      - id: ruff-format
  - repo: local
    hooks:
      - id: mypy
        name: mypy (configured in pyproject.toml [tool.mypy])
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
