# The same checks as .ci/run: ruff lint (with import sorting) and ruff format, configured in
# pyproject.toml. Install once with `pip install pre-commit && pre-commit install`.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff
      - id: ruff-format
