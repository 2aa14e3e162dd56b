"""Reports: ``OUT/report/index.html`` with PNG figures and tables, rebuilt from ``results.h5`` alone.

A job's ``report(h5, rep)`` reads the open results file and adds sections, figures, tables and checks to a
:class:`ReportBuilder`; :func:`build_report` adds the run's header, the resolved scene and every ``/checks``
entry, and writes the page.  Nothing in a report comes from anywhere but ``results.h5``.
"""
from __future__ import annotations

import html
import json
import logging
from pathlib import Path

import h5py

log = logging.getLogger(__name__)

__all__ = ["ReportBuilder", "build_report"]


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, bytes):
        return v.decode()
    try:
        import numpy as np

        if isinstance(v, np.floating):
            return f"{float(v):.6g}"
        if isinstance(v, np.bool_):
            return str(bool(v))
    except ImportError:  # pragma: no cover
        pass
    return str(v)


class ReportBuilder:
    """Collects the pieces of a report page; figures are saved as PNG next to it."""

    def __init__(self, folder: Path, title: str):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.title = title
        self._parts: list[str] = []
        self.figures: list[str] = []
        self.tables: list[tuple[str, list[str], list[list]]] = []

    def section(self, title: str, text: str = "") -> None:
        self._parts.append(f"<h2>{html.escape(title)}</h2>")
        if text:
            self._parts.append(f"<p>{html.escape(text)}</p>")

    def text(self, text: str) -> None:
        self._parts.append(f"<p>{html.escape(text)}</p>")

    def figure(self, fig, name: str, caption: str = "") -> str:
        import matplotlib.pyplot as plt

        fname = f"{name}.png"
        fig.savefig(self.folder / fname, dpi=110, bbox_inches="tight")
        plt.close(fig)
        self.figures.append(fname)
        self._parts.append(
            f'<figure><img src="{html.escape(fname)}" alt="{html.escape(caption or name)}" style="max-width:900px">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")
        return fname

    def table(self, title: str, header: list[str], rows: list[list]) -> None:
        self.tables.append((title, list(header), [list(r) for r in rows]))
        head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in r) + "</tr>" for r in rows)
        self._parts.append(f"<h3>{html.escape(title)}</h3><table><tr>{head}</tr>{body}</table>")

    def check(self, name: str, value: float, tolerance: float, passed: bool, detail: str = "") -> None:
        self.table(f"Check: {name}", ["value", "tolerance", "result", "detail"],
                   [[value, tolerance, "PASS" if passed else "FAIL", detail]])

    def write(self) -> Path:
        css = ("body{font-family:sans-serif;max-width:1000px;margin:auto;padding:1em}"
               "table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #aaa;padding:2px 8px}"
               "th{background:#eee}.pass{color:green}.fail{color:#b00}pre{background:#f6f6f6;padding:0.5em;"
               "overflow:auto}")
        page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(self.title)}</title>"
                f"<style>{css}</style></head><body><h1>{html.escape(self.title)}</h1>"
                + "\n".join(self._parts) + "</body></html>")
        path = self.folder / "index.html"
        tmp = path.with_suffix(".html.tmp")
        tmp.write_text(page)
        tmp.replace(path)
        return path


def pyplot():
    """matplotlib's pyplot on the Agg backend (reports are written without a display), imported on first use so
    that a run that writes no figure never loads matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def report_checks(h5: h5py.File, rep: ReportBuilder) -> None:
    """Every ``/checks/<name>`` of a results file into the report (``rep.check``: value, tolerance, pass, detail)."""
    if "checks" in h5:
        for name, grp in h5["checks"].items():
            a = grp.attrs
            rep.check(name, float(a["value"]), float(a["tolerance"]), bool(a["passed"]), str(a.get("detail", "")))


def _checks_table(h5: h5py.File, rep: ReportBuilder) -> None:
    if "checks" not in h5:
        return
    rows = []
    for name, grp in h5["checks"].items():
        a = grp.attrs
        rows.append([name, float(a["value"]), float(a["tolerance"]), "PASS" if bool(a["passed"]) else "FAIL",
                     _fmt(a.get("detail", ""))])
    rep.section("Checks", "Each check compares a measured value against its tolerance (from results.h5 /checks).")
    rep.table("Checks", ["check", "value", "tolerance", "result", "detail"], rows)


def build_report(out: Path) -> Path:
    """Rebuild ``OUT/report/index.html`` from ``OUT/results.h5``."""
    from .registry import get_job

    out = Path(out)
    path = out / "results.h5"
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: is {out} the output folder of a run?")
    with h5py.File(path, "r") as h5:
        job_name = _fmt(h5.attrs.get("job", ""))
        scene = json.loads(_fmt(h5.attrs.get("scene_json", "{}")))
        name = scene.get("run", {}).get("name", job_name)
        rep = ReportBuilder(out / "report", f"grain2biot report: {name}")
        rep.text(f"job {job_name}; status {_fmt(h5.attrs.get('status', '?'))}; "
                 f"grain2biot {_fmt(h5.attrs.get('grain2biot_version', '?'))}; "
                 f"created {_fmt(h5.attrs.get('created_utc', '?'))}")
        if scene.get("run", {}).get("description"):
            rep.text(scene["run"]["description"])
        get_job(job_name).report(h5, rep)
        _checks_table(h5, rep)
        rep.section("Resolved scene")
        rep._parts.append(f"<pre>{html.escape(json.dumps(scene, indent=2))}</pre>")
    page = rep.write()
    log.info("report written to %s", page)
    return page
