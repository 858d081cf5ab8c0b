"""The verdicts page: one row per claim of the paper, read from the committed study folders, with one verdict word.

:func:`build_rows` reads every ``DIR/*/study.json`` (the LightTrack, LIBERO-style and Bridge co-training
studies) and ``DIR/*/analysis.json`` (the Problems 1-3 diagnostics of ``dsd-bench analyze``), finds each claim's
measured difference and interval, and applies the rule of :mod:`dsd_bench.studies.verdict_rules`;
:func:`render_page` writes the markdown (``dsd-bench verdicts`` writes it to ``leaderboard/verdicts.md``).

* A claim is measured by the newest protocol folder that holds it: folders of one study are ordered by the
  ``version`` in their ``study.json``, then the ``_vN`` of their name, then their number of training seeds; the
  first that holds the comparison is used and named in its row. A claim no folder holds says ``not measured``.
* Rows are read defensively (``.get``): a comparison row may carry ``seeds``, ``seed_sd`` and ``interval``
  (what its interval resamples: ``two-level`` or ``trials``) or not. Without ``interval`` the level is inferred: *run-level* for the
  LightTrack study from protocol v2 with more than one training seed (its two-level bootstrap: seeds, then
  starts), *trial-level* otherwise (matched trials resampled, training seeds pooled, not resampled).

* The average (scope ``all``) is read only from a study that has measured every suite over the same training
  seeds, not one that names them in ``study.json`` while still running.

>>> claim = Claim("b", "x", "libero", "DSD-BIN", "BIN", "success", 3.8, "Table 2", scope="all")
>>> row = {"b": "DSD-BIN [argmax]", "a": "BIN [argmax]", "metric": "success", "n_pairs": 500}
>>> rows = [{**row, "scope": s, "difference": 4.0, "low": -1.0, "high": 9.0} for s in SUITES]
>>> rows.append({**row, "scope": "all", "difference": 4.2, "low": 2.0, "high": 6.3, "n_pairs": 2000})
>>> doc = {"format": "dsd-bench-libero-study", "version": 1, "seeds": [0], "suites": list(SUITES),
...        "table": {"comparisons": rows}}
>>> m = measure(claim, "argmax", [Study("libero_study", doc)])
>>> m.study, m.difference, m.level, m.trials, verdict(m.low, m.high, claim.paper)
('libero_study', 4.2, 'trial-level, 1 seed', 2000, 'replicated')
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

from dsd_bench.studies.verdict_rules import NOT_MEASURED, VERDICTS, paper_position, verdict

__all__ = ["Claim", "Study", "Measurement", "CLAIMS", "DECODINGS", "SUITES", "load_studies", "measure",
           "build_rows", "render_page", "DATE_PREFIX"]

DECODINGS = ("argmax", "median")
SUITES = ("spatial", "object", "goal", "long")
SUITE_NAMES = {"spatial": "Spatial", "object": "Object", "goal": "Goal", "long": "Long", "all": "average"}
FORMATS = {"dsd-bench-lighttrack-study": "lighttrack", "dsd-bench-libero-study": "libero",
           "dsd-bench-bridge-mix-study": "bridge"}
#: The line of the page that changes from one run of the command to the next.
DATE_PREFIX = "Date: "
#: How each study's differences are shown: (scale of the stored value per metric, unit, digits).
UNITS = {("lighttrack", "dtw"): (100.0, "DTW x1e-2", 2), ("lighttrack", "success"): (100.0, "points", 1),
         ("libero", "success"): (1.0, "points", 1), ("bridge", "success"): (1.0, "points", 1),
         ("problems", "speed_invariance"): (1.0, "fraction", 3),
         ("problems", "cross_dataset_agreement"): (1.0, "fraction", 3),
         ("problems", "distortion_mean_deg"): (1.0, "deg", 2)}


@dataclass(frozen=True)
class Claim:
    """One claim: ``b - a`` of ``metric`` in ``family``'s study, the paper's value (``None``: a direction only,
    ``side``) and where the paper states it; ``scope``: the LIBERO suite or ``all`` (the average);
    ``kind``: ``comparison`` or ``interaction`` (Bridge: co-training gain of ``b`` minus that of ``a``)."""

    group: str
    text: str
    family: str
    b: str
    a: str
    metric: str
    paper: float | None
    source: str
    side: int | None = None
    scope: str | None = None
    kind: str = "comparison"


def _claims() -> tuple[Claim, ...]:
    from dsd_bench.studies.libero_tables import PAPER

    t1 = "Table 1 (tab:triangle), Sec. 6.1"
    out = [Claim("a", f"LightTrack mean DTW, {d} vs {r}", "lighttrack", d, r, "dtw", p, t1)
           for d, r, p in (("DSD-BIN", "BIN", -0.409), ("DSD-BEAST", "BEAST", -0.278))]
    # DSD-BEAST[hold,fitdir]: the recorded fix of DSD-BEAST's codec ceiling (issue 31), held to the paper's DSD-BEAST;
    # /degree=2 against BEAST/degree=2: both with the recorded fix of BEAST's closed loop (each codec at its strength)
    for i, scope in [(4, "all"), *enumerate(SUITES)]:
        for d, r in (("DSD-BIN", "BIN"), ("DSD-BEAST", "BEAST"), ("DSD-BEAST[hold,fitdir]", "BEAST"),
                     ("DSD-BEAST[hold,fitdir]/degree=2", "BEAST/degree=2")):
            pd, pr = ("DSD-BEAST", "BEAST") if "BEAST" in d else (d, r)   # the paper's methods of the same claim
            out.append(Claim("b", f"LIBERO {SUITE_NAMES[scope]} success, {d} vs {r}", "libero", d, r, "success",
                             round(PAPER[pd][i] - PAPER[pr][i], 1), "Table 2 (tab:libero), Sec. 6.2"
                             + ("" if (d, r) == (pd, pr) else f": {pd} vs {pr}"), scope=scope))
    t3 = "Table 3 (tab:simplerenv), Sec. 6.3"
    out += [Claim("c", "Bridge co-training gain of DSD-BIN (mix vs bridge-only)", "bridge", "DSD-BIN-mix",
                  "DSD-BIN-bridge", "success", 2.7, t3 + " text"),
            Claim("c", "Bridge co-training gain of BIN (mix vs bridge-only)", "bridge", "BIN-mix", "BIN-bridge",
                  "success", -7.0, t3),
            Claim("c", "Bridge interaction: DSD-BIN's co-training gain minus BIN's", "bridge", "DSD-BIN", "BIN",
                  "success", 9.7, t3 + " (+2.7 - (-7.0))", kind="interaction"),
            Claim("c", "Bridge co-trained, DSD-BIN-mix vs BIN-mix", "bridge", "DSD-BIN-mix", "BIN-mix", "success",
                  10.3, t3 + " text (CI 5.0-15.7)"),
            Claim("c", "Bridge-only, DSD-BIN-bridge vs BIN-bridge", "bridge", "DSD-BIN-bridge", "BIN-bridge",
                  "success", 0.7, t3 + " text")]
    for n, metric, side, what in ((1, "speed_invariance", 1, "speed invariance of direction tokens"),
                                  (2, "cross_dataset_agreement", 1, "cross-dataset token agreement"),
                                  (3, "distortion_mean_deg", -1, "direction distortion, mean")):
        for d, r in (("DSD-BIN", "BIN"), ("DSD-BEAST", "BEAST")):
            out.append(Claim("d", f"Problem {n}: {what}, {d} vs {r}", "problems", d, r, metric, None,
                             f"Sec. 4.{n}, Fig. 2 (fig:placeholder); no number", side=side))
    paper_dtw, paper_mix = out[0].paper, 10.3
    out.append(Claim("bounds", "LightTrack mean DTW, DSD-BIN vs BIN[minmax]", "lighttrack", "DSD-BIN",
                     "BIN[minmax]", "dtw", paper_dtw, t1 + ": DSD-BIN vs BIN (q01/q99)"))
    for i, scope in [(4, "all"), *enumerate(SUITES)]:
        out.append(Claim("bounds", f"LIBERO {SUITE_NAMES[scope]} success, DSD-BIN vs BIN[minmax]", "libero",
                         "DSD-BIN", "BIN[minmax]", "success", round(PAPER["DSD-BIN"][i] - PAPER["BIN"][i], 1),
                         "Table 2: DSD-BIN vs BIN (q01/q99)", scope=scope))
    out.append(Claim("bounds", "Bridge co-trained, DSD-BIN-mix vs BIN[minmax]-mix", "bridge", "DSD-BIN-mix",
                     "BIN[minmax]-mix", "success", paper_mix, t3 + ": DSD-BIN-mix vs BIN-mix (q01/q99)"))
    return tuple(out)


CLAIMS = _claims()


@dataclass(frozen=True)
class Study:
    """A committed study folder's name and its parsed ``study.json`` (or ``analysis.json``)."""

    name: str
    doc: dict

    @property
    def family(self) -> str | None:
        if self.doc.get("format") in FORMATS:
            return FORMATS[self.doc["format"]]
        rows = self.doc.get("rows")
        if isinstance(rows, list) and rows and all(isinstance(r, dict) and "speed_invariance" in r for r in rows):
            return "problems"
        return None

    @property
    def seeds(self) -> int:
        return _count(self.doc.get("seeds"), 1)

    def order(self) -> tuple:
        """Newest protocol first: ``version``, then the name's ``_vN``, then training seeds; then the name."""
        m = re.search(r"_v(\d+)$", self.name)
        return (-int(self.doc.get("version") or 1), -(int(m.group(1)) if m else 1), -self.seeds, self.name)


@dataclass(frozen=True)
class Measurement:
    """A claim's measured ``difference`` and 95 % interval (in the page's unit), where and how it was measured."""

    study: str
    difference: float
    low: float
    high: float
    level: str
    seeds: int
    trials: int
    seed_sd: float | None = None


def _count(value, default: int) -> int:
    if isinstance(value, (list, tuple)):
        return len(value)
    return int(value) if isinstance(value, (int, float)) and value > 0 else default


def _read_json(path: Path) -> dict:
    from dsd_bench.errors import UsageError

    try:
        doc = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: not valid JSON ({exc}); expected a study.json or analysis.json written by "
                         "dsd-bench") from exc
    if not isinstance(doc, dict):
        raise UsageError(f"{path}: expected a JSON object, received a {type(doc).__name__}")
    return doc


def load_studies(studies_dir) -> list[Study]:
    """Every folder of ``studies_dir`` with a ``study.json`` of a known study or an ``analysis.json`` of Problems
    1-3 diagnostics, by folder name. A missing ``studies_dir`` or a file that is not JSON raises
    :class:`~dsd_bench.errors.UsageError` naming the path."""
    from dsd_bench.errors import UsageError

    root = Path(studies_dir)
    if not root.is_dir():
        raise UsageError(f"--studies-dir {str(root)!r}: not a directory; expected the leaderboard/ folder of a "
                         "dsd-bench checkout (run from its root, or pass --studies-dir)")
    out = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        for name in ("study.json", "analysis.json"):
            if (folder / name).is_file():
                study = Study(folder.name, _read_json(folder / name))
                if study.family is not None:
                    out.append(study)
    return out


def _level(row: dict, study: Study, seeds: int) -> str:
    said = row.get("interval")
    if isinstance(said, dict):
        said = " ".join(str(v) for v in said.values())
    if isinstance(said, str) and said.strip():
        run = any(w in said.lower() for w in ("two-level", "run-level", "cluster", "seed"))   # not "trials"
    else:
        run = study.family == "lighttrack" and int(study.doc.get("version") or 1) >= 2
    if seeds > 1 and run:
        return f"run-level, {seeds} seeds"
    return f"trial-level, {seeds} seed" + ("s pooled" if seeds > 1 else "")


def _find(claim: Claim, decoding: str, study: Study) -> dict | None:
    """The row of ``study`` that measures ``claim`` under ``decoding`` (``None`` if it holds none)."""
    doc, fam = study.doc, study.family
    if fam == "lighttrack":
        rows = (doc.get("table") or {}).get("comparisons") or []
        names = (f"{claim.b} @ {decoding}", f"{claim.a} @ {decoding}")
    elif fam == "libero":
        names = (f"{claim.b} [{decoding}]", f"{claim.a} [{decoding}]")
        every = [r for r in (doc.get("table") or {}).get("comparisons") or []
                 if (r.get("b"), r.get("a")) == names and r.get("metric", claim.metric) == claim.metric]
        per_suite = [r for r in every if r.get("scope") in SUITES]
        if claim.scope == "all" and (not set(SUITES) <= {r.get("scope") for r in per_suite}
                                     or len({_count(r.get("seeds"), study.seeds) for r in per_suite}) > 1):
            return None     # the suites measured so far, or over unequal seeds, are not the paper's 4-suite average
        rows = [r for r in every if r.get("scope") == claim.scope]
    else:
        table = ((doc.get("tables") or {}).get("by_decoding") or {}).get(decoding) or {}
        if claim.kind == "interaction":
            return next((r for r in table.get("interactions") or []
                         if (r.get("dsd"), r.get("raw")) == (claim.b, claim.a)), None)
        rows, names = table.get("comparisons") or [], (claim.b, claim.a)
    return next((r for r in rows if (r.get("b"), r.get("a")) == names
                 and r.get("metric", claim.metric) == claim.metric), None)


def _problems(claim: Claim, study: Study) -> Measurement | None:
    rows = {r.get("codec"): r for r in study.doc["rows"]}
    b, a = rows.get(claim.b, {}).get(claim.metric), rows.get(claim.a, {}).get(claim.metric)
    if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in (a, b)):
        return None
    d = float(b) - float(a)
    trials = _count(rows[claim.b].get("n_eval"), 0)
    return Measurement(study.name, d, d, d, f"exact: a codec property of {trials} held-out synthetic chunks",
                       1, trials)


def measure(claim: Claim, decoding: str, studies) -> Measurement | None:
    """``claim``'s measurement under ``decoding`` from the first study (newest protocol first) that holds it."""
    for study in sorted((s for s in studies if s.family == claim.family), key=Study.order):
        if claim.family == "problems":
            found = _problems(claim, study)
            if found is not None:
                return found
            continue
        row = _find(claim, decoding, study)
        if row is None or not all(isinstance(row.get(k), (int, float)) for k in ("difference", "low", "high")):
            continue
        scale = UNITS[(claim.family, claim.metric)][0]
        seeds = _count(row.get("seeds"), study.seeds)
        sd = row.get("seed_sd")
        return Measurement(study.name, scale * row["difference"], scale * row["low"], scale * row["high"],
                           _level(row, study, seeds), seeds,
                           _count(row.get("n_pairs", row.get("n_trials")), 0),
                           None if not isinstance(sd, (int, float)) else scale * sd)
    return None


def build_rows(studies_dir) -> list[dict]:
    """One dict per page row: ``claim``, ``decoding``, ``measurement`` (or ``None``), ``verdict`` (a word of
    :data:`~dsd_bench.studies.verdict_rules.VERDICTS` or ``not measured``) and ``position`` of the paper's value.
    A claim measured under no decoding is one row (decoding ``argmax, median``)."""
    studies = load_studies(studies_dir)
    out = []
    for claim in CLAIMS:
        decodings = ("-",) if claim.family == "problems" else DECODINGS
        found = [(d, measure(claim, d, studies)) for d in decodings]
        if all(m is None for _, m in found):
            found = [(", ".join(decodings), None)]
        for d, m in found:
            word = NOT_MEASURED if m is None else verdict(m.low, m.high, claim.paper, claim.side)
            pos = "-" if m is None else paper_position(m.low, m.high, claim.paper)
            out.append({"claim": claim, "decoding": d, "measurement": m, "verdict": word, "position": pos})
    return out


def _num(x: float, digits: int) -> str:
    return f"{x:+.{digits}f}"


def _cells(row: dict) -> list[str]:
    c, m = row["claim"], row["measurement"]
    _, unit, digits = UNITS[(c.family, c.metric)]
    paper = f"{c.paper:+.{3 if c.metric == 'dtw' else 1}f}" if c.paper is not None else ("+" if c.side > 0 else "-") + " (direction only)"
    first = [c.text, f"{paper} {unit} ({c.source})"]
    if m is None:
        return first + ["-", row["decoding"], "-", "-", "-", "-", NOT_MEASURED]
    ci = _num(m.difference, digits) + ("" if m.low == m.high else f" [{_num(m.low, digits)}, {_num(m.high, digits)}]")
    level = m.level + ("" if m.seed_sd is None else f"; between-seed sd {m.seed_sd:.{digits}f}")
    size = f"{m.seeds} / {m.trials}" if c.family != "problems" else f"- / {m.trials} chunks"
    return first + [f"`{m.study}`", row["decoding"], ci, level, size, row["position"], f"**{row['verdict']}**"]


HEADER = ["claim", "paper (source)", "study folder", "decoding", "measured Δ [95 % CI]", "interval",
          "training seeds / matched trials", "paper's value vs CI", "verdict"]
GROUPS = {"a": "(a) LightTrack: path tracking under speed-varied demos (Problem 1)",
          "b": "(b) LIBERO-style: success, DSD vs raw (average and each suite)",
          "c": "(c) Bridge co-training: the gain from the mixture and its interaction with DSD",
          "d": "(d) Problems 1-3: the representation diagnostics, before any learning",
          "bounds": "The bounds question: DSD-BIN against BIN with min/max bounds (BIN[minmax])"}

NOTES = {"d": "Synthetic chunks of two datasets built with different statistics (`leaderboard/problems/README.md`): "
              "*replicated* here says the codec behaves as Sec. 4 describes on data made to show it, not that the "
              "problem limits a trained policy.",
         "bounds": "The paper has no BIN[minmax] rival: its BIN uses q01/q99 bounds (OpenVLA-style), so each row "
                   "holds DSD-BIN's gain over the paper's BIN against DSD-BIN's gain over BIN[minmax]."}

RULE = [
    "A claim is a signed difference B - A (the paper's sign convention: DSD minus raw, mixture minus bridge-only, "
    "...) with the paper's value P; the paper's side is the sign of P (for a claim the paper makes without a "
    "number, the direction it states). [L, H] is the measured 95 % interval of the same difference.",
    "",
    "- **replicated**: the interval excludes 0 on the paper's side (L > 0 for a + claim, H < 0 for a - claim);",
    "- **reversed**: the interval excludes 0 on the other side;",
    "- **not replicated**: the interval contains 0 (L <= 0 <= H) and excludes P: the data rule out the paper's "
    "effect without showing one of their own;",
    "- **inconclusive**: the interval contains 0 and P (or contains 0 and the paper gives no number).",
    "",
    "An endpoint equal to 0 counts as containing 0. The size of the effect does not enter the word (the benchmark's "
    "absolute levels are not the paper's: another policy, simulated suites); the column *paper's value vs CI* says "
    "whether P lies inside, above or below the interval. The rule is `dsd_bench.studies.verdict_rules.verdict`.",
    "",
    "*Interval*: **run-level** resamples training seeds, then matched trials within them (a claim about the "
    "method); **trial-level** resamples matched trials only, stratified by task, with the training seeds pooled: "
    "with one seed it describes that one training run, and reruns of one seed have spread several times wider "
    "(issue 31: DSD-BIN minus BIN on Spatial, argmax, +2.6 to +16.0 over four runs). *exact*: a deterministic "
    "property of the codec, no sampling interval. Each row uses the newest protocol folder that holds it "
    "(study.json `version`, then the folder's `_vN`, then more training seeds).",
]


def _decoding_lines(rows: list[dict]) -> list[str]:
    by_claim: dict = {}
    for r in rows:
        if r["claim"].family != "problems":
            by_claim.setdefault(r["claim"], {})[r["decoding"]] = r["verdict"]
    lines = ["| claim | argmax | median | does the verdict depend on the decoding? |", "|---|---|---|---|"]
    changed = both = 0
    for claim, words in by_claim.items():
        a, m = words.get("argmax", NOT_MEASURED), words.get("median", NOT_MEASURED)
        if NOT_MEASURED in (a, m):
            answer = NOT_MEASURED
        else:
            both += 1
            changed += a != m
            answer = "**depends**" if a != m else "same"
        lines.append(f"| {claim.text} | {a} | {m} | {answer} |")
    return [f"The verdict changes with the decoding for {changed} of the {both} claims measured under both "
            "(same checkpoints, decoded by argmax and by the median of each token's distribution; the paper uses "
            "parallel decoding with one distribution per position and does not name the rule, Sec. 6 Setup, so "
            "its values are compared with both).", ""] + lines


def render_page(rows: list[dict], command: str, date: str) -> str:
    """The markdown page of :func:`build_rows`' rows; ``date`` is the only line that varies between runs."""
    counts = {w: sum(r["verdict"] == w for r in rows) for w in (*VERDICTS, NOT_MEASURED)}
    lines = ["# Verdicts: what the committed studies say about the paper's claims", "",
             f"Made by `{command}` from the committed study folders (run from the repository root; rerunning it "
             "on the same folders gives this file again, apart from the date).", "", f"{DATE_PREFIX}{date}", "",
             "Rows: " + ", ".join(f"{n} {w}" for w, n in counts.items()) + ".", "", "## The rule", "", *RULE]
    for group, title in GROUPS.items():
        lines += ["", f"## {title}", "", *([NOTES[group], ""] if group in NOTES else []),
                  "| " + " | ".join(HEADER) + " |", "|---" * len(HEADER) + "|"]
        lines += ["| " + " | ".join(_cells(r)) + " |" for r in rows if r["claim"].group == group]
    lines += ["", "## The decoding question: does the verdict depend on argmax vs median?", "",
              *_decoding_lines(rows), ""]
    return "\n".join(lines)
