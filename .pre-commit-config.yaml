# pre-commit hooks: the same checks as CI (.ci/run), with the ruff and mypy of the active
# environment (`pip install -e ".[test]"` brings them), so local and CI versions cannot drift.
# Install with: pip install pre-commit && pre-commit install
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (configured in pyproject.toml [tool.mypy])
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
