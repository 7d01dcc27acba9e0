"""Tables of metrics rows and of verdicts, as plain text, Markdown and HTML: one place for all.

A *metrics row* is a dict whose first key is its label (a scenario's
:attr:`~drake_pio.scenarios.base.ScenarioResult.metrics`, a sweep's rows, a benchmark's rows);
a table's columns are every key in order of first appearance, its cells floats in ``%.4g``.
A *claim* is the dict of ``drake-pio reproduce``'s claims protocol (``claim``, ``measured``,
``verdict``, optional ``reference``; see :mod:`drake_pio.reproduce`); its verdict's wording
is read into a class (:func:`verdict_class`) that colours it.

This module depends on numpy only, so every layer that prints a table (the scenarios, the
sweep's command line, the benchmarks, ``reproduce``) imports it downward
(docs/decisions/tables.md).
"""

from __future__ import annotations

import html
import re

import numpy as np

__all__ = ["VERDICT_MARK", "claims_html", "claims_md", "claims_table_html", "claims_table_md",
           "format_cell", "format_table", "md_cell", "metrics_html", "metrics_md",
           "table_columns", "verdict_class"]


def table_columns(rows: list[dict]) -> list[str]:
    """Every key of the metrics rows, in order of first appearance (a table's columns)."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    return keys


def format_cell(value) -> str:
    """A metrics cell as text: floats in %.4g, None empty."""
    if isinstance(value, (float, np.floating)):
        return f"{value:.4g}"
    return "" if value is None else str(value)


def format_table(rows: list[dict]) -> str:
    """A plain-text table of metrics rows (floats in %.4g)."""
    if not rows:
        return "(no metrics)"
    keys = table_columns(rows)
    table = [keys] + [[format_cell(r.get(k)) for k in keys] for r in rows]
    widths = [max(len(row[j]) for row in table) for j in range(len(keys))]
    lines = ["  ".join(c.ljust(w) if j == 0 else c.rjust(w) for j, (c, w) in enumerate(zip(row, widths)))
             for row in table]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def md_cell(value) -> str:
    """A Markdown table cell: :func:`format_cell` with ``|`` escaped and newlines as spaces."""
    return format_cell(value).replace("|", "\\|").replace("\n", " ")


def metrics_md(rows: list[dict]) -> list[str]:
    """The lines of a Markdown table of metrics rows (none for no rows)."""
    if not rows:
        return []
    keys = table_columns(rows)
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(md_cell(r.get(k)) for k in keys) + " |" for r in rows]
    return lines


def metrics_html(rows: list[dict]) -> str:
    """An HTML ``<table class='metrics'>`` of metrics rows (empty for no rows)."""
    if not rows:
        return ""
    keys = table_columns(rows)
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(format_cell(r.get(k)))}</td>" for k in keys) + "</tr>"
                   for r in rows)
    return f"<table class='metrics'><tr>{head}</tr>{body}</table>"


#: Words of a verdict, by what they say.
_PARTIAL = re.compile(r"\b(part\w*|mixed|qualitative\w*)\b")
_FAIL = re.compile(r"\b(not|no|fails?|failed|contradicted|refuted)\b")
_PASS = re.compile(r"\b(reproduced|holds|confirmed|pass|ok|yes)\b")


def verdict_class(verdict: str) -> str:
    """``"pass"``, ``"fail"``, ``"partial"`` or ``"other"`` from a verdict's wording.

    The verdict's head (before its first ':' ';' '(' or dash) decides first: "partly
    reproduced: acceptable, and not worse ..." is partial, whatever its explanation says;
    "reproduced with X; not with Y" (a pass head, a negation after it) is partial too.
    """
    v = str(verdict).lower()
    head = re.split(r"[:;(\u2014]| - ", v, maxsplit=1)[0]
    if _PARTIAL.search(head):
        return "partial"
    if _FAIL.search(head):
        return "fail"
    if _PARTIAL.search(v):
        return "partial"
    if _FAIL.search(v):
        return "partial" if _PASS.search(head) else "fail"
    return "pass" if _PASS.search(v) else "other"


#: The mark of each verdict class.
VERDICT_MARK = {"pass": "✅", "fail": "❌", "partial": "⚠️", "other": "•"}


def _marked(verdict) -> str:
    return f"{VERDICT_MARK[verdict_class(verdict)]} {verdict}"


def claims_md(claims: list[dict]) -> list[str]:
    """One Markdown bullet per claim: mark, verdict, claim, reference, what was measured."""
    lines = []
    for c in claims:
        ref = f" ({c['reference']})" if c.get("reference") else ""
        lines.append(f"- {VERDICT_MARK[verdict_class(c['verdict'])]} **{c['verdict']}** — "
                     f"*{c['claim']}*{ref}. Measured: {c['measured']}")
    return lines


def claims_html(claims: list[dict]) -> str:
    """The claims as HTML ``<div class='claim pass|fail|partial|other'>`` blocks."""
    items = []
    for c in claims:
        ref = f" <span class='ref'>({html.escape(str(c['reference']))})</span>" if c.get("reference") else ""
        cls = verdict_class(c["verdict"])
        items.append(f"<div class='claim {cls}'><div class='verdict'>{VERDICT_MARK[cls]} "
                     f"{html.escape(str(c['verdict']))}</div><div class='text'>"
                     f"{html.escape(str(c['claim']))}{ref}</div><div class='measured'>Measured: "
                     f"{html.escape(str(c['measured']))}</div></div>")
    return "".join(items) or "<div class='claim other'>(no claim registered for this figure)</div>"


def claims_table_md(claims: list[tuple[str, dict]]) -> list[str]:
    """The lines of the Markdown verdict table of ``(scenario, claim)`` pairs.

    Columns ``scenario | claim | measured | verdict``, the verdict with its mark.
    """
    lines = ["| scenario | claim | measured | verdict |", "|---|---|---|---|"]
    lines += ["| " + " | ".join(md_cell(x) for x in (sid, c["claim"], c["measured"],
                                                     _marked(c["verdict"]))) + " |"
              for sid, c in claims]
    return lines


def claims_table_html(claims: list[tuple[str, dict]]) -> str:
    """The HTML verdict table of ``(scenario, claim)`` pairs (empty for none)."""
    if not claims:
        return ""
    return ("<table><tr><th>scenario</th><th>claim</th><th>measured</th><th>verdict</th></tr>"
            + "".join(f"<tr><td>{html.escape(s)}</td><td style='text-align:left'>"
                      f"{html.escape(str(c['claim']))}</td><td>{html.escape(str(c['measured']))}"
                      f"</td><td>{VERDICT_MARK[verdict_class(c['verdict'])]} "
                      f"{html.escape(str(c['verdict']))}</td></tr>" for s, c in claims)
            + "</table>")
