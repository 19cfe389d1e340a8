# pre-commit hooks: the same checks as CI (.ci/run), with the ruff of the active environment
# (`pip install -e ".[test]"` brings it), so local and CI versions cannot drift.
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
