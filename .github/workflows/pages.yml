name: pages

# Publishes the leaderboard as a GitHub Pages site: `dsd-bench leaderboard build --html` writes
# leaderboard/index.html (every table of leaderboard/README.md, each row's status and provenance, links to the
# studies) and each study's study.html from the committed submissions and study folders; the folder is uploaded
# as the Pages artifact and deployed. The pages are self-contained (no CDN, no network request) and git-ignored.

on:
  push:
    branches: [main]
    paths:
      - "leaderboard/**"
      - "dsd_bench/leaderboard/**"
      - "dsd_bench/analysis/html_*.py"
      - ".github/workflows/pages.yml"
  workflow_dispatch:

permissions:
  contents: read
  pages: write
  id-token: write

concurrency:
  group: pages
  cancel-in-progress: true

jobs:
  build:
    runs-on: ubuntu-latest
    timeout-minutes: 20
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: "Install dsd-bench (no torch: the pages need only the submissions and the study folders)"
        run: |
          python -m pip install --upgrade pip
          python -m pip install -c requirements/lock-py311.txt -e .
      - name: Build the leaderboard and its study pages
        run: dsd-bench leaderboard build --html
      - name: Check that README.md is what the submissions give
        run: dsd-bench leaderboard check
      - uses: actions/upload-pages-artifact@v3
        with:
          path: leaderboard

  deploy:
    needs: build
    runs-on: ubuntu-latest
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - id: deployment
        uses: actions/deploy-pages@v4
