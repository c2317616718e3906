"""Property-based: any YAML text and any overrides give a valid Config or a ConfigError."""

import dataclasses
import typing
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fastslow.config import Config, ConfigError, load_config


def key_names(cls: type, out: set[str]) -> set[str]:
    for f in dataclasses.fields(cls):
        out.add(f.name)
        tp = typing.get_type_hints(cls)[f.name]
        args = typing.get_args(tp)
        for t in (tp, *args):
            if dataclasses.is_dataclass(t):
                key_names(t, out)
    return out


KEYS = sorted(key_names(Config, set()))
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["1e-3", "1e5", "random", "offline", "cpu", "cuda:0", "HalfCheetah-v5"]),
)
keys_st = st.one_of(st.sampled_from(KEYS), st.text(min_size=1, max_size=8))
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(keys_st, inner, max_size=4)
    ),
    max_leaves=12,
)
recipes = st.dictionaries(st.sampled_from([*KEYS, "bogus"]), values, max_size=6)
override_text = st.builds(
    lambda k, v: f"{k}={v}",
    st.lists(st.sampled_from([*KEYS, "0", "x"]), min_size=1, max_size=3).map(".".join),
    st.one_of(
        scalars.map(
            lambda v: yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip()
        ),
        st.text(max_size=10),
    ),
)
FUZZ = settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def check(path: Path, overrides: list[str]) -> None:
    try:
        cfg = load_config(path, overrides)
    except ConfigError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc)
    else:
        assert isinstance(cfg, Config)


@FUZZ
@given(data=recipes, overrides=st.lists(override_text, max_size=3))
def test_structured_recipes_and_overrides(tmp_path: Path, data, overrides) -> None:
    path = tmp_path / "fuzz.yaml"
    path.write_text(yaml.safe_dump(data))
    check(path, overrides)


@FUZZ
@given(text=st.text(max_size=200))
def test_arbitrary_text(tmp_path: Path, text: str) -> None:
    path = tmp_path / "fuzz.yaml"
    path.write_text(text, encoding="utf-8")
    check(path, [])


@FUZZ
@given(blob=st.binary(max_size=200))
def test_arbitrary_bytes(tmp_path: Path, blob: bytes) -> None:
    path = tmp_path / "fuzz.yaml"
    path.write_bytes(blob)
    check(path, [])
