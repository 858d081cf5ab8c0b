name: leaderboard

on:
  pull_request:
    paths:
      - "leaderboard/**"
      - "dsd_bench/leaderboard.py"
      - ".github/workflows/leaderboard.yml"

jobs:
  check:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Install dsd-bench
        run: |
          python -m pip install --upgrade pip
          python -m pip install torch==2.13.0
          python -m pip install -e ".[dev]"
      - name: Validate submissions against the schema
        run: python -m pytest -q tests/test_leaderboard.py
      - name: Check README.md is generated from submissions/
        run: dsd-bench leaderboard check
