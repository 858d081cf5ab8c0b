"""Episode records and summaries read back: every line checked, a record of another run refused, and any input
either loads or raises the package's own error (a property test)."""

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dsd_bench.errors import DSDBenchError
from dsd_bench.harness.records import (RecordError, RecordWriter, RunMismatchError, check_same_run, make_record,
                                    read_records, settings_hash, truncated_tail)
from dsd_bench.harness.summary import read_summary, summary_document

RECORD = dict(suite="lighttrack", task="t", task_id=0, episode=0, seed=7, success=True, steps=3,
              termination="success", policy="p", codec="BIN", settings_hash="0123456789abcdef")


def _write(path, *lines):
    path.write_text("".join(line + "\n" for line in lines))
    return path


def test_a_json_line_that_is_not_an_object_is_named(tmp_path):
    f = _write(tmp_path / "e.jsonl", json.dumps(make_record(**RECORD)), "12")
    with pytest.raises(RecordError, match=r"e.jsonl:2: expected a JSON object \(one episode record\), received 12"):
        read_records(f)
    with pytest.raises(RecordError, match=r"l.jsonl:1: expected a JSON object .*received \[1, 2\]"):
        read_records(_write(tmp_path / "l.jsonl", "[1, 2]"))


@pytest.mark.parametrize("field, value, expected", [
    ("task_id", "0", "an integer >= 0"),
    ("episode", -1, "an integer >= 0"),
    ("seed", 1.5, "an integer >= 0"),
    ("task_id", True, "an integer >= 0"),
    ("success", 1, "true or false"),
    ("termination", "exploded", r"one of \['success', 'safety_stop', 'terminated', 'truncated', 'sim_unstable'\]"),
    ("steps", "9", "an integer >= 0 or null"),
    ("dtw", "0.1", "a finite number or null"),
    ("policy", 3, "a string or null"),
    ("settings_hash", [], "a string or null"),
    ("path", "none", r"a list of \[u, v\] pairs or null"),
])
def test_a_wrongly_typed_field_is_named_with_its_line(tmp_path, field, value, expected):
    rec = {**make_record(**RECORD), field: value}
    f = _write(tmp_path / "e.jsonl", json.dumps(make_record(**{**RECORD, "episode": 1})), json.dumps(rec))
    with pytest.raises(RecordError, match=rf"e.jsonl:2: field '{field}': expected {expected}, received "):
        read_records(f)


def test_a_record_lacking_fields_and_bad_bytes_are_named(tmp_path):
    with pytest.raises(RecordError, match=r"e.jsonl:1: record lacks fields \['seed'\]"):
        read_records(_write(tmp_path / "e.jsonl", json.dumps({k: v for k, v in RECORD.items() if k != "seed"})))
    (tmp_path / "b.jsonl").write_bytes(b"\xff\xfe\n")
    with pytest.raises(RecordError, match=r"b.jsonl:1: not a valid JSON record"):
        read_records(tmp_path / "b.jsonl")
    with pytest.raises(RecordError, match="cannot read the records"):
        read_records(tmp_path / "missing.jsonl")


def test_records_of_one_run_and_of_two(tmp_path):
    a = make_record(**RECORD)
    b = make_record(**{**RECORD, "episode": 1, "settings_hash": "ffffffffffffffff"})
    f = _write(tmp_path / "e.jsonl", json.dumps(a), json.dumps(b))
    assert len(read_records(f)) == 2   # no run to check against: read as they are
    with pytest.raises(RunMismatchError, match=r"e.jsonl:2: a record of another run: settings hash "
                                               r"'ffffffffffffffff', but the run it is read into \(.*e.jsonl:1\) "
                                               r"has '0123456789abcdef'"):
        read_records(f, same_run=True)
    settings = {"suite": "lighttrack", "policy": "q", "seed": 0}
    with pytest.raises(RunMismatchError, match=r"e.jsonl:1: a record of another run: policy 'p', but the run it is "
                                               r"read into \(run.json\) has 'q'"):
        read_records(f, settings=settings)
    # records from before the hash are matched by suite and policy only
    old = {k: v for k, v in a.items() if k != "settings_hash"}
    check_same_run([old], {"suite": "lighttrack", "policy": "p", "settings_hash": settings_hash(settings)})


def test_settings_hash_is_stable_and_refuses_non_json():
    s = {"suite": "lighttrack", "policy": "random", "seed": 0, "env_overrides": {"a": 1, "b": [1, 2]}}
    assert settings_hash(s) == settings_hash(dict(reversed(list(s.items()))))
    assert settings_hash(s) != settings_hash({**s, "seed": 1})
    with pytest.raises(RecordError, match="run settings: expected a JSON object, received list"):
        settings_hash([])
    with pytest.raises(RecordError, match="run settings: not JSON data"):
        settings_hash({"x": float("nan")})


def test_truncated_tail_only_for_an_unfinished_last_line(tmp_path):
    whole = json.dumps(make_record(**RECORD))
    f = tmp_path / "e.jsonl"
    f.write_text(whole + "\n" + whole[:30])
    assert truncated_tail(f) == (2, 30)
    assert read_records(f, allow_truncated=True) == [json.loads(whole)]
    f.write_text(whole + "\n" + whole)   # a whole record without its newline: kept
    assert truncated_tail(f) is None and len(read_records(f)) == 2
    with RecordWriter(f) as w:
        w.write(make_record(**{**RECORD, "episode": 1}))
    assert [r["episode"] for r in read_records(f)] == [0, 0, 1]


def test_read_summary_checks_types_and_the_run(tmp_path):
    rec = make_record(**RECORD)
    doc = summary_document([rec], {"suite": "lighttrack", "policy": "p", "settings_hash": "0123456789abcdef"})
    (tmp_path / "summary.json").write_text(json.dumps(doc))
    assert read_summary(tmp_path)["overall"]["n"] == 1
    with pytest.raises(RunMismatchError, match=r"\$.episodes\[0\]: a record of another run: policy 'p', but the run "
                                               r"it is read into \(summary\) has 'random'"):
        read_summary({**doc, "policy": "random"})
    with pytest.raises(RecordError, match=r"summary \$.temperature: expected a finite number or null, received 'x'"):
        read_summary({**doc, "temperature": "x"})
    with pytest.raises(RecordError, match=r"summary \$.episodes\[0\]: field 'seed'"):
        read_summary({**doc, "episodes": [{**rec, "seed": "7"}]})
    settings = {"suite": "lighttrack", "policy": "p"}
    with pytest.raises(RunMismatchError, match=r"summary \$.settings_hash: '0123456789abcdef' is not the hash of its "
                                               r"settings"):
        read_summary({**doc, "settings": settings})
    (tmp_path / "bad.json").write_text("[1]")
    with pytest.raises(RecordError, match=r"bad.json: expected a JSON object \(a run's summary\), received \[1\]"):
        read_summary(tmp_path / "bad.json")
    with pytest.raises(RecordError, match="cannot read the summary"):
        read_summary(tmp_path / "missing.json")


# --- property: any bytes, any JSON value: loaded, or the package's own error ---------------------------------

JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                    lambda children: st.lists(children, max_size=4)
                    | st.dictionaries(st.text(max_size=8), children, max_size=4), max_leaves=12)
FIELDS = st.sampled_from(sorted({*RECORD, "return", "dtw", "score", "path", "temperature", "decode", "x"}))
# a valid record with some fields replaced by arbitrary JSON: reaches past the first check
MUTATED = st.builds(lambda changes, drop: {**{k: v for k, v in make_record(**RECORD).items() if k not in drop},
                                           **changes},
                    st.dictionaries(FIELDS, JSON, max_size=3), st.sets(FIELDS, max_size=2))
LINE = (st.binary(max_size=40) | JSON.map(lambda v: json.dumps(v).encode())
        | MUTATED.map(lambda r: json.dumps(r).encode()))
PROPERTY = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                             HealthCheck.too_slow])


@PROPERTY
@given(lines=st.lists(LINE, max_size=4), newline=st.booleans(), options=st.sampled_from(
    [{}, {"same_run": True}, {"allow_truncated": True}, {"settings": {"suite": "lighttrack", "policy": "p"}}]))
def test_read_records_loads_or_raises_record_error(tmp_path_factory, lines, newline, options):
    f = tmp_path_factory.mktemp("prop") / "episodes.jsonl"
    f.write_bytes(b"\n".join(lines) + (b"\n" if newline else b""))
    try:
        records = read_records(f, **options)
    except RecordError:
        return
    assert all(isinstance(r, dict) and isinstance(r["success"], bool) for r in records)


@PROPERTY
@given(doc=JSON | st.builds(lambda eps, extra: {**summary_document([make_record(**RECORD)], {"policy": "p"}),
                                                 "episodes": eps, **extra},
                            st.lists(MUTATED, max_size=3), st.dictionaries(
                                st.sampled_from(["suite", "policy", "settings", "settings_hash", "temperature",
                                                 "codec", "episodes"]), JSON, max_size=2)))
def test_read_summary_loads_or_raises_the_packages_error(tmp_path_factory, doc):
    f = tmp_path_factory.mktemp("prop") / "summary.json"
    f.write_text(json.dumps(doc))
    for source in (f, doc) if not isinstance(doc, str) else (f,):   # a string is a path
        try:
            read_summary(source)
        except DSDBenchError:
            pass


@PROPERTY
@given(data=st.binary(max_size=60))
def test_read_summary_of_any_bytes_loads_or_raises_record_error(tmp_path_factory, data):
    f = tmp_path_factory.mktemp("prop") / "summary.json"
    f.write_bytes(data)
    try:
        read_summary(f)
    except RecordError:
        pass
