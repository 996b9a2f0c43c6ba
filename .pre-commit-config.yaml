# The checks that .ci/run runs, on every commit: `pip install pre-commit && pre-commit install`.
# Local hooks on the tools of the test extra (pip install -e ".[test]"), so that no hook
# repository has to be fetched and the versions are the ones CI uses.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check
        language: system
        types: [python]
      - id: clang-format
        name: clang-format --dry-run -Werror
        entry: clang-format --dry-run -Werror
        language: system
        files: ^radsfm/csrc/.*\.(h|cc)$
      - id: mypy
        name: mypy radsfm
        entry: mypy radsfm
        language: system
        pass_filenames: false
        types: [python]
