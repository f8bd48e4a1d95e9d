"""APA-style formatting of statistics for the report's results paragraphs.

``p`` without a leading zero (``p = .034``, ``p < .001``), statistics with their
degrees of freedom (``t(5) = 2.41``, ``chi2(3) = 10.56`` written as χ²), intervals as
``95% CI [a, b]``. Functions return plain text.
"""

from __future__ import annotations

import math


def num(value: float, digits: int = 2) -> str:
    """A number with ``digits`` decimals; ``n/a`` for NaN/None."""
    if value is None or not math.isfinite(float(value)):
        return "n/a"
    return f"{float(value):.{digits}f}"


def prop(value: float, digits: int = 3) -> str:
    """A proportion without the leading zero (APA: values that cannot exceed 1)."""
    text = num(value, digits)
    return text.replace("0.", ".", 1) if text.startswith(("0.", "-0.")) else text


def p_value(p: float) -> str:
    """``p = .034``, ``p < .001``; ``p = n/a`` when undefined."""
    if p is None or not math.isfinite(float(p)):
        return "p = n/a"
    if p < 0.001:
        return "p < .001"
    return f"p = {prop(p, 3)}"


def ci(low: float, high: float, digits: int = 2, proportion: bool = False) -> str:
    """``95% CI [low, high]``."""
    fmt = prop if proportion else num
    return f"95% CI [{fmt(low, digits)}, {fmt(high, digits)}]"


def stat(name: str, df: float | tuple[float, float] | None, value: float,
         digits: int = 2) -> str:  # fmt: skip
    """``t(5) = 2.41``, ``F(1, 5) = 3.20``, ``chi2(3)`` as ``χ²(3) = 10.56``, ``z = 1.96``."""
    label = {"chi2": "χ²"}.get(name, name)
    if df is None:
        return f"{label} = {num(value, digits)}"
    dfs = df if isinstance(df, tuple) else (df,)
    text = ", ".join(f"{d:g}" if float(d).is_integer() else f"{d:.2f}" for d in dfs)
    return f"{label}({text}) = {num(value, digits)}"


def estimate(name: str, value: float, low: float, high: float, digits: int = 2,
             proportion: bool = False) -> str:  # fmt: skip
    """``d' = 1.56, 95% CI [0.98, 2.15]``."""
    fmt = prop if proportion else num
    return f"{name} = {fmt(value, digits)}, {ci(low, high, digits, proportion)}"
