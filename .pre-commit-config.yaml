# Optional: `pre-commit install` runs these before each commit. Local hooks use the
# project venv's ruff and mypy (installed by `pip install -e '.[test]'`): no network
# at commit time, and the same versions and configuration (pyproject.toml) as .ci/run.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (files from pyproject.toml)
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
