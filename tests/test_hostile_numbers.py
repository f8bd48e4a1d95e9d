"""The number syntax of the text readers (:mod:`synergy_core.io.syntax`), by property."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from synergy_core.io.syntax import MAX_NUMBER_CHARS, decimal, whole


@settings(derandomize=True, max_examples=300, database=None)
@given(st.floats(allow_nan=False, allow_infinity=False))
def test_every_double_as_written_reads_back_exactly(x):
    for text in (repr(x), f"{x:.17g}", f"{x:.6e}"):
        assert decimal(text) == float(text)


@settings(derandomize=True, max_examples=300, database=None)
@given(st.text(min_size=1, max_size=60))
def test_only_decimal_syntax_is_a_number(text):
    value = decimal(text)
    if value is None:
        return
    assert len(text) <= MAX_NUMBER_CHARS
    assert text.isascii() and "_" not in text and text.strip() == text
    assert not any(c in text.lower() for c in "xnaitf")  # no hex, nan, inf, True
    assert value == float(text)


def test_what_python_reads_but_the_formats_do_not():
    for text in ("1_0", "0x10", "\u0661", "infinity", "nan", " 1", "1 ", "True", "1,5", "+",
                 ".", "e5", "1e", "9" * 41):  # fmt: skip
        assert decimal(text) is None, text
    assert decimal("nan", special=True) != decimal("nan", special=True)  # NaN where allowed
    assert [whole(t) for t in ("0", "007", "1_0", "\u0661", "-1", "9" * 14)] == [
        0, 7, None, None, None, None]  # fmt: skip
