"""The one YAML loader every user file and ``--set`` value goes through (YAML 1.2 floats)."""

import math

import pytest
import yaml

from mixed_coord.core.errors import ConfigError
from mixed_coord.core.io import ConfigLoader, load_yaml, read_yaml

# (text, expected value): the YAML 1.2 core-schema float forms, hand-evaluated, and
# the forms whose reading stays as SafeLoader's (YAML 1.1) today.
TABLE = [
    ("1e6", 1000000.0),  # YAML 1.2: a float (1.1: the string '1e6')
    ("5e-3", 0.005),
    ("-2E+3", -2000.0),
    ("+1e+2", 100.0),
    ("2e0", 2.0),
    ("1.0e5", 100000.0),  # 1.1 needs a sign in the exponent
    ("-.5", -0.5),  # 1.1 allows no sign before '.5'
    (".5", 0.5),
    ("1.", 1.0),
    ("0.005", 0.005),
    ("-.inf", -math.inf),
    (".Inf", math.inf),
    ("1_000", 1000),  # kept from YAML 1.1 (1.2 reads a string): an int, as today
    ("1_000.5", 1000.5),  # kept from YAML 1.1, as today
    ("0x1F", 31),  # an int, as today
    ("12", 12),  # ints stay ints
    ("-7", -7),
    ("089", "089"),  # neither a 1.1 int nor a float: a string, as today
    ("e5", "e5"),
    ("1e", "1e"),
    ("1.5.2", "1.5.2"),
    ("1 e6", "1 e6"),
    ("'5e-3'", "5e-3"),  # quoted: a string
    ("yes", True),  # booleans are YAML 1.1's, as today
    ("none", "none"),
    ("~", None),
]


@pytest.mark.parametrize("text, expected", TABLE, ids=[t for t, _ in TABLE])
def test_load_yaml_reads_yaml_1_2_floats_and_keeps_the_rest(text, expected):
    got = load_yaml(text)
    assert type(got) is type(expected) and got == expected


def test_nan_and_the_loader_leaves_safe_loader_unchanged():
    assert math.isnan(load_yaml(".nan"))
    assert load_yaml("[5e-3, {tau_s: 1e-2}]") == [0.005, {"tau_s": 0.01}]
    # The resolver lives on the subclass only: the global SafeLoader still reads YAML 1.1.
    assert yaml.safe_load("5e-3") == "5e-3"
    assert issubclass(ConfigLoader, yaml.SafeLoader) and ConfigLoader is not yaml.SafeLoader
    # Safe: no arbitrary Python objects.
    with pytest.raises(yaml.YAMLError):
        load_yaml("!!python/object/apply:os.system ['true']")


def test_read_yaml_uses_the_loader(tmp_path):
    f = tmp_path / "x.yaml"
    f.write_text("time: {ts_s: 1e-2, steps: 1e3}\n")
    assert read_yaml(f) == {"time": {"ts_s": 0.01, "steps": 1000.0}}
    f.write_text("a: [1e6\n")
    with pytest.raises(ConfigError, match="not valid YAML at line"):
        read_yaml(f)


def test_jsonable_pins_the_one_rule_for_non_finite_numbers_numpy_and_containers():
    import dataclasses
    import json

    import numpy as np

    from mixed_coord.core.io import jsonable

    # non-finite floats, Python and numpy alike: inf -> "inf", -inf -> "-inf" (never "inf"), nan -> null
    assert jsonable(math.inf) == "inf" and jsonable(-math.inf) == "-inf" and jsonable(math.nan) is None
    assert jsonable(np.float64("-inf")) == "-inf" and jsonable(np.float32("inf")) == "inf"
    assert jsonable(np.float64("nan")) is None and jsonable(1.5) == 1.5 and jsonable(-0.0) == 0.0
    # numpy scalars become the Python types, arrays nested lists (with the rule inside)
    for value, want in [
        (np.int64(3), 3),
        (np.int8(-2), -2),
        (np.float32(0.5), 0.5),
        (np.bool_(True), True),
        (np.bool_(False), False),
    ]:
        got = jsonable(value)
        assert got == want and type(got) is type(want), (value, got)
    assert jsonable(np.array([[1.0, -np.inf], [np.nan, np.inf]])) == [[1.0, "-inf"], [None, "inf"]]
    assert jsonable(np.arange(3)) == [0, 1, 2] and type(jsonable(np.arange(3))[0]) is int
    # ints, bools, strings and None unchanged; tuples -> lists; keys -> strings; dataclasses -> dicts

    @dataclasses.dataclass
    class Point:
        x: float
        tags: tuple

    data = {
        "a": (1, -math.inf),
        2: True,
        "s": "inf",
        "n": None,
        "p": Point(math.inf, ("u", np.int64(1))),
        "_private": [math.nan],
    }
    want = {"a": [1, "-inf"], "2": True, "s": "inf", "n": None, "p": {"x": "inf", "tags": ["u", 1]}, "_private": [None]}
    assert jsonable(data) == want
    json.dumps(jsonable(data), allow_nan=False)  # plain JSON: no NaN / Infinity tokens
    # skip_private leaves out "_" keys at every depth (mixed-coord analyze's plotting series)
    assert jsonable({"_s": 1, "k": {"_t": 2, "u": 3}}, skip_private=True) == {"k": {"u": 3}}
