# The checks of .ci/run, before each commit: `pre-commit install` once, then `git commit` runs them
# (or `pre-commit run --all-files`). Local hooks, so nothing is fetched from a git host:
# ruff in pre-commit's own environment at the version the dev extra pins; mypy from the active
# environment (`pip install -e ".[dev]"`), since it needs the project's dependencies.
# The hooks check and do not rewrite: fix with `ruff check --fix .` and `ruff format .`.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: python
        additional_dependencies: [ruff==0.17.7]
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: python
        additional_dependencies: [ruff==0.17.7]
        types_or: [python, pyi]
        require_serial: true
      - id: mypy
        name: mypy
        entry: mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false
        require_serial: true
