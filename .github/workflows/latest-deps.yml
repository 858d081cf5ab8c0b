name: latest-deps

# Non-blocking early warning: installs dsd-bench without requirements/lock-py311.txt (the newest releases that
# pyproject.toml's bounds admit) and runs the fast tests (.ci/latest-deps). A failure here means an upstream
# release breaks a fresh unlocked install; the locked install of .ci/run is unaffected.

on:
  schedule:
    - cron: "17 5 * * 1"   # Mondays, 05:17 UTC
  workflow_dispatch:

jobs:
  latest:
    runs-on: ubuntu-latest
    timeout-minutes: 45
    continue-on-error: true
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Headless rendering libraries
        # .ci/apt-packages less Debian's chromium (Ubuntu has it only as a snap; its runners ship Google Chrome
        # and chromedriver, which tests/browser finds on PATH)
        run: sudo apt-get update -qq && sudo apt-get install -y -qq $(grep -v -e '^#' -e '^chromium' .ci/apt-packages)
      - name: Unlocked install and the fast tests
        env:
          PIP_EXTRA_INDEX_URL: https://download.pytorch.org/whl/cpu   # torch==2.13.0 as the CPU build
        run: bash .ci/latest-deps
