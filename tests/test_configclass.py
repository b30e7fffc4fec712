"""The strict config loader: wrong keys and wrong types fail with the key, class and file named."""
import copy
from dataclasses import dataclass, field

import pytest

from robots.configclass import ConfigError, apply_override, deep_merge, from_dict, parse_override, to_dict


@dataclass
class Inner:
    gain: float = 1.0
    names: list[str] = field(default_factory=list)


@dataclass
class Outer:
    size: int
    inner: Inner = field(default_factory=Inner)
    weights: dict[str, float] = field(default_factory=dict)


def test_builds_nested_and_converts_ints_to_floats():
    cfg = from_dict(Outer, {"size": 3, "inner": {"gain": 2, "names": ["a"]}, "weights": {"x": 1}}, "f.yaml")
    assert cfg.size == 3 and cfg.inner.gain == 2.0 and isinstance(cfg.inner.gain, float)
    assert cfg.inner.names == ["a"] and cfg.weights == {"x": 1.0}
    assert to_dict(cfg) == {"size": 3, "inner": {"gain": 2.0, "names": ["a"]}, "weights": {"x": 1.0}}


def test_unknown_key_names_key_class_file_and_suggestion():
    with pytest.raises(ConfigError) as err:
        from_dict(Outer, {"size": 1, "inner": {"gian": 2.0}}, "cfg/robot/g1.yaml")
    msg = str(err.value)
    assert "gian" in msg and "Inner" in msg and "cfg/robot/g1.yaml" in msg and "gain" in msg


def test_wrong_type_and_missing_key():
    with pytest.raises(ConfigError, match="expected an integer"):
        from_dict(Outer, {"size": "big"}, "f")
    with pytest.raises(ConfigError, match="missing required key 'size'"):
        from_dict(Outer, {}, "f")


def test_overrides_must_name_existing_keys():
    data = {"a": {"b": 1}}
    path, value = parse_override("a.b=[1, 2]")
    assert apply_override(data, path, value) == {"a": {"b": [1, 2]}}
    with pytest.raises(ConfigError, match="a.c"):
        apply_override(data, ["a", "c"], 3)
    assert deep_merge({"a": {"b": 1, "c": 2}}, {"a": {"b": 5}}) == {"a": {"b": 5, "c": 2}}


def test_differing_keys_names_changed_added_and_removed_leaves_in_dotted_form():
    from robots.configclass import differing_keys

    a = {"gain": 1.0, "inner": {"x": 1, "y": [1, 2], "deep": {"z": 0}}, "only_a": 3}
    b = {"gain": 1.0, "inner": {"x": 2, "y": [1, 2], "deep": {"z": 0, "w": 1}}, "only_b": 4}
    assert differing_keys(a, b) == ["inner.deep.w", "inner.x", "only_a", "only_b"]
    assert differing_keys(a, copy.deepcopy(a)) == []
    assert differing_keys({"k": {"v": 1}}, {"k": 1}) == ["k"]  # a section against a value
