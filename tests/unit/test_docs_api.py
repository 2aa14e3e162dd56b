"""docs/API.md runs: every ```python block, in order, in one namespace, in a temporary folder.

Each block asserts its own physics (porosity range of a jammed disk packing, Biot's identities on an RVE,
Terzaghi's column against the exact series with the convergence order of P2-P1 / BDF2, the cross-scale metric);
this test only fails when one of them does, or when a block no longer runs.
"""
import re
import tempfile
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "API.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_api_doc_blocks_run_in_order(tmp_path, monkeypatch):
    blocks = python_blocks(DOC.read_text())
    assert len(blocks) >= 5        # packing, RVE, hand-over, Terzaghi, scene + results.h5 + report
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))     # the doc's mkdtemp() lands in tmp_path
    ns: dict = {"__name__": "api_doc"}
    for i, code in enumerate(blocks):
        exec(compile(code, f"{DOC.name}[block {i + 1}]", "exec"), ns)


def test_public_names_resolve():
    """Every name in each package's __all__ resolves (the lazy exports point at existing objects)."""
    import continuum
    import grainscale
    import upscaling
    import workflows

    for pkg in (grainscale, upscaling, continuum, workflows):
        missing = [n for n in pkg.__all__ if getattr(pkg, n, None) is None]
        assert not missing, (pkg.__name__, missing)
