"""The worked examples of docs/harmonic-balance.md print what the docs say."""

import re
from pathlib import Path

DOCS = Path(__file__).parents[1] / "docs" / "harmonic-balance.md"


def test_the_documented_clearance_oscillator_prints_what_the_docs_say(capsys):
    # docs/harmonic-balance.md, "The clearance oscillator": its code block run as it is prints
    # the text block after it (the folds against pyHarm-os's in benchmarks/hb_pyharm.py, the
    # closed forms in tests/test_hb.py).
    text = DOCS.read_text(encoding="utf-8")
    part = text[text.index("### The clearance oscillator") :]
    code = re.search(r"```python\n(.*?)```", part, re.S).group(1)
    shown = re.search(r"```text\n(.*?)```", part, re.S).group(1)
    exec(compile(code, str(DOCS), "exec"), {"__name__": "docs_example"})
    assert capsys.readouterr().out == shown
