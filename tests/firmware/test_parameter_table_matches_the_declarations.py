"""``firmware/README.md``'s parameter table against the declarations (``BY_NAME``), the one
source: every row's default, range, unit and text as declared, no row for a parameter
that does not exist, and a row for every parameter but the launcher-written tether
geometry, the gain schedule and the predictive governor's model (described in the README's
prose, thousands of them)."""

from __future__ import annotations

import re
from pathlib import Path

from firmware.parameters import BY_NAME

README = Path(__file__).parents[2] / "firmware" / "README.md"
ROW = re.compile(r"^\| `([A-Z0-9_]+)` \| ([^|]*) \| ([^|]*) \| ([^|]*) \| (.*) \|$")
PROSE_ONLY = re.compile(r"^(SCH\d|SCH_COUNT|TETH_ATT\d_|WNCH_POS\d_|PGM\d_)")


def _table() -> dict[str, list[str]]:
    lines = README.read_text().splitlines()
    start = lines.index("| name | default | range | unit | what |") + 2
    rows = {}
    for line in lines[start:]:
        m = ROW.match(line)
        if m is None:
            break
        rows[m.group(1)] = [g.strip() for g in m.groups()[1:]]
    return rows


def test_every_row_is_as_declared_and_every_parameter_has_one():
    rows = _table()
    assert len(rows) > 50  # the table was found and read whole
    unknown = sorted(set(rows) - set(BY_NAME))
    assert not unknown, f"rows for no declared parameter: {unknown}"
    for name, (default, span, unit, what) in rows.items():
        d = BY_NAME[name]
        assert default == f"{d.default:g}", name
        assert span == f"{d.minimum:g} .. {d.maximum:g}", name
        assert (unit, what) == (d.unit, d.description), name
    missing = [n for n in BY_NAME if n not in rows and not PROSE_ONLY.match(n)]
    assert not missing, f"declared but not in firmware/README.md's table: {missing}"
