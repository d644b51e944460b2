"""docs/extending.md: the code blocks marked ``<!-- run -->`` run as written (components pass their
checkers)."""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "extending.md"


def test_the_examples_of_the_extension_guide_run():
    blocks = re.findall(r"<!-- run -->\n```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 3
    namespace: dict = {"__name__": "extending_docs"}
    for block in blocks:
        exec(compile(block, str(DOC), "exec"), namespace)  # noqa: S102 - our own documentation
    assert {"SoftMaxPool", "TinyBackbone", "PointwiseBEVDecoder", "RandomClips"} <= set(namespace)
