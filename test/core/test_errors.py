"""Values quoted into messages are cut to a readable length (errors.quote)."""

import ast

import pytest

from mixed_coord.core.errors import QUOTE_LIMIT, ConfigError, quote


@pytest.mark.parametrize(
    "value, expected",
    [
        ("ring", "'ring'"),
        (0.005, "0.005"),
        (None, "None"),
        ([1500, 1700], "[1500, 1700]"),
        ("a" * 78, "'" + "a" * 78 + "'"),  # 80 characters quoted: kept whole
        ("a" * 79, "'" + "a" * 75 + "...' (79 characters)"),  # 81: cut to 80 with the ellipsis
        ("it's" * 30, '"' + "it's" * 18 + "it'" + '..." (120 characters)'),  # the repr's own quotes kept
    ],
)
def test_quote_keeps_short_values_and_cuts_long_ones(value, expected):
    assert quote(value) == expected


def test_quote_of_a_long_list_counts_its_items():
    text = "[" + ", ".join(str(i) for i in range(100)) + "]"
    assert quote(list(range(100))) == text[: QUOTE_LIMIT - 3] + "... (100 items)"


def test_quote_never_splits_an_escape_and_stays_bounded():
    for value in ("\x00" * 500, "é" * 500, "\U0001f600" * 500, "line\n" * 500):
        q = quote(value)
        head = q.rsplit(" (", 1)[0]
        assert len(head) <= QUOTE_LIMIT and q.endswith(f"({len(value)} characters)")
        prefix = ast.literal_eval(head[:-4] + head[-1])  # without the ellipsis: a whole repr of a prefix
        assert prefix and value.startswith(prefix)


def test_config_error_messages_are_bounded():
    text = "root:x:0:0:root:/root:/bin/bash " * 100
    msg = str(ConfigError("", text.strip(), "must be a mapping", "/etc/passwd"))
    assert msg.startswith("/etc/passwd: <top level>: invalid value 'root:x:0:0:root:/root:/bin/bash root:")
    assert f"...' ({len(text.strip())} characters); must be a mapping" in msg and len(msg) < 200
    long_key = "k" * 3000
    msg = str(ConfigError(f"time.{long_key}", 1, "unknown key"))
    assert len(msg) < 200 and "(3005 characters)" in msg and "\n" not in msg
