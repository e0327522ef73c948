# pre-commit install   (then every commit runs these; `pre-commit run -a` runs them on all files)
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (the rules in pyproject.toml)
        entry: python -m ruff check --force-exclude
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format (check only; `ruff format livedance tests` fixes it)
        entry: python -m ruff format --check --force-exclude
        language: system
        types: [python]
      - id: quick-tests
        name: quick tests (no JACK or X server needed)
        entry: python -m pytest -q -x -m "not live" tests/test_config.py tests/test_layers.py
        language: system
        pass_filenames: false
        stages: [pre-push]
