name: leaderboard

# Validates every submission, checks README.md is generated from them, and re-runs each changed
# submission whose policy runs here on a CPU (`dsd-bench leaderboard verify`): scripted, random,
# module:factory, and checkpoints whose weights are in the checkout with their recorded SHA-256.
# torch is installed only when such a checkpoint needs it.

on:
  pull_request:
    paths:
      - "leaderboard/**"
      - "dsd_bench/leaderboard/**"
      - ".github/workflows/leaderboard.yml"

jobs:
  check:
    runs-on: ubuntu-latest
    timeout-minutes: 90
    env:
      MUJOCO_GL: egl
      PYTHONPATH: ${{ github.workspace }}   # module:factory policies kept in the repository import from its root
    steps:
      - uses: actions/checkout@v4
        with:
          fetch-depth: 0   # the base branch, to find the changed submissions
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Headless rendering libraries
        # .ci/apt-packages less Debian's chromium (Ubuntu has it only as a snap; its runners ship Google Chrome
        # and chromedriver, which tests/browser finds on PATH)
        run: sudo apt-get update -qq && sudo apt-get install -y -qq $(grep -v -e '^#' -e '^chromium' .ci/apt-packages)
      - name: Install dsd-bench (no torch)
        run: |
          python -m pip install --upgrade pip
          python -m pip install -c requirements/lock-py311.txt -e ".[dev]"
      - name: Changed submissions
        id: changed
        run: |
          base="origin/${{ github.base_ref }}"
          if git diff --quiet "$base"...HEAD -- dsd_bench/leaderboard leaderboard/schema.json .github/workflows/leaderboard.yml; then
            files=$(git diff --name-only --diff-filter=AMR "$base"...HEAD -- 'leaderboard/submissions/*.json' | tr '\n' ' ')
          else   # the checker itself changed: re-run every submission it can
            files=$(ls leaderboard/submissions/*.json | tr '\n' ' ')
          fi
          echo "files=$files" >> "$GITHUB_OUTPUT"
          echo "submissions to verify: ${files:-none}"
      - name: Install what re-running them needs (torch only for a present reference-VLA checkpoint)
        if: steps.changed.outputs.files != ''
        run: |
          extras=$(dsd-bench leaderboard verify --print-extras ${{ steps.changed.outputs.files }} | paste -sd, -)
          echo "extras: ${extras:-none}"
          if [ -n "$extras" ]; then
            case ",$extras," in
              *,torch,*) python -m pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu ;;
            esac
            python -m pip install -c requirements/lock-py311.txt -e ".[dev,$extras]"
          fi
      - name: Validate submissions against the schema
        run: python -m pytest -q tests/test_leaderboard.py tests/leaderboard dsd_bench/leaderboard
      - name: Check README.md is generated from submissions/
        run: dsd-bench leaderboard check
      - name: Re-run the changed submissions (fails on a mismatch)
        if: steps.changed.outputs.files != ''
        timeout-minutes: 60
        # each submission: all its episodes, or the first K per task that fit 8 minutes by its recorded wall time
        run: dsd-bench leaderboard verify --time-limit 480 ${{ steps.changed.outputs.files }}
