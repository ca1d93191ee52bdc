"""Hostile scenario files: every rejected file gets a one-line ScenarioError, nothing else escapes."""

import tomllib
from pathlib import Path

from hypothesis import HealthCheck, given, settings, strategies as st

from agents.scenario import ScenarioError, parse

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted((ROOT / "configs").glob("*.toml"))
BASES = [tomllib.loads(p.read_text()) for p in CONFIGS]

scalars = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                    st.text(max_size=8), st.just(10**9), st.just(-1), st.just(0))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=12)


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(value), repr(value))
    if isinstance(value, (int,)):
        return str(value)
    if isinstance(value, str):
        return '"' + value.encode("unicode_escape").decode().replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{" + ", ".join(f'"{k}" = {_toml(v)}' for k, v in value.items()) + "}"


def dump(doc: dict) -> str:
    top = [f"{k} = {_toml(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    tables = [f"[{k}]\n" + "\n".join(f'"{kk}" = {_toml(vv)}' for kk, vv in v.items())
              for k, v in doc.items() if isinstance(v, dict)]
    return "\n".join(top + tables) + "\n"


def _one_line(exc: ScenarioError) -> None:
    text = str(exc)
    assert text and "\n" not in text and "Traceback" not in text


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(range(len(BASES))), st.data())
def test_mutated_scenarios_load_or_fail_in_one_line(base, data):
    doc = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASES[base].items()}
    section = data.draw(st.sampled_from(sorted(doc)))
    if isinstance(doc[section], dict) and doc[section]:
        key = data.draw(st.sampled_from(sorted(doc[section]) + ["unknown_key"]))
        doc[section][key] = data.draw(values)
    else:
        doc[section] = data.draw(values)
    try:
        parse(dump(doc), origin="fuzz.toml", base_dir=ROOT / "configs")
    except ScenarioError as exc:
        _one_line(exc)


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=300))
def test_random_text_fails_in_one_line(text):
    try:
        parse(text, origin="fuzz.toml")
    except ScenarioError as exc:
        _one_line(exc)
