"""The report's static HTML page (``index.html``): plain HTML + inline CSS, no JavaScript, no
external resources; figures are relative links to PNG files next to it.

``write_index(out, header, sections, screenshot=None)``: ``header`` is the dict of
:func:`verification.report.header_info`; ``sections`` the section dicts of the report (title,
status, message, seconds, cases, figures [{file, data, caption}], tables [{caption, columns,
rows}], claims [{claim, measured, tolerance, pass}], markdown).
"""
from __future__ import annotations

import html
import pathlib

CSS = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1250px; color: #222;
       line-height: 1.35; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; border-bottom: 2px solid #ccc; padding-bottom: 0.2em; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.6em 0 1em 0; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 2px 6px; text-align: left; vertical-align: top; }
th { background: #eee; }
td.num { text-align: right; font-family: monospace; }
.pass { color: #11661f; font-weight: bold; }
.fail { color: #b00020; font-weight: bold; }
.missing { color: #8a6d00; font-weight: bold; }
.verdict { font-size: 1.2em; padding: 0.3em 0.6em; display: inline-block; border: 2px solid; }
figure { margin: 0.8em 0 1.4em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; max-width: 1000px; }
.meta td { border: none; padding: 1px 10px 1px 0; }
caption { caption-side: top; text-align: left; font-style: italic; padding-bottom: 3px; }
nav a { margin-right: 1em; }
"""


def _e(x) -> str:
    return html.escape(str(x))


def _num(x) -> str:
    if isinstance(x, bool):
        return _e(x)
    if isinstance(x, float):
        return f"{x:.4g}" if abs(x) < 1e4 else f"{x:.4e}"
    return _e(x)


def _secs(x) -> str:
    return f"{x:.1f}" if isinstance(x, (int, float)) else ""


def _table(columns, rows, caption=None, numeric=True) -> str:
    out = ["<table>"]
    if caption:
        out.append(f"<caption>{_e(caption)}</caption>")
    out.append("<tr>" + "".join(f"<th>{_e(c)}</th>" for c in columns) + "</tr>")
    for r in rows:
        cells = []
        for c in r:
            cls = ' class="num"' if numeric and isinstance(c, (int, float)) else ""
            cells.append(f"<td{cls}>{_num(c)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _claims(claims) -> str:
    out = ["<table>", "<tr><th>claim</th><th>measured</th><th>tolerance</th><th>verdict</th></tr>"]
    for c in claims:
        v = '<span class="pass">PASS</span>' if c["pass"] else '<span class="fail">FAIL</span>'
        tol = "" if c.get("tolerance") is None else _num(c["tolerance"])
        out.append(f"<tr><td>{_e(c['claim'])}</td><td class=\"num\">{_num(c['measured'])}</td>"
                   f"<td class=\"num\">{tol}</td><td>{v}</td></tr>")
    out.append("</table>")
    return "\n".join(out)


def page(header: dict, sections: list[dict], screenshot: str | None = None) -> str:
    """The HTML text of the report."""
    n = sum(len(s["claims"]) for s in sections)
    n_pass = sum(c["pass"] for s in sections for c in s["claims"])
    failed = [s for s in sections if s["status"] == "failed"]
    ok = n_pass == n and not failed
    verdict = (f'<span class="verdict {"pass" if ok else "fail"}">{"PASS" if ok else "FAIL"}: '
               f"{n_pass} of {n} claims pass"
               + (f", {len(failed)} section(s) failed" if failed else "") + "</span>")
    h = header
    meta = [("package", f"{h['package']} {h['version']}"), ("git revision", h["git"]),
            ("machine", f"{h['platform']}; {h['cpus']} CPUs ({h['cpu']})"),
            ("python", h["python"]), ("date", h["date"]),
            ("level / runner", f"{h['level']} / {h['runner']}"),
            ("command", h.get("command", "")),
            ("wall time (sections)",
             f"{h['wall_seconds']:.1f} s" if h.get("wall_seconds") else ""),
            ("load average", h.get("load", ""))]
    body = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
            f"<title>vesicle-relax verification report ({_e(h['level'])})</title>",
            f"<style>{CSS}</style></head><body>",
            "<h1>vesicle-relax verification report</h1>",
            '<table class="meta">' + "".join(f"<tr><td><b>{_e(k)}</b></td><td>{_e(v)}</td></tr>"
                                             for k, v in meta) + "</table>",
            f"<p>{verdict}</p>",
            "<nav>" + "".join(f'<a href="#{_e(s["name"])}">{_e(s["title"])}</a>'
                              for s in sections) + "</nav>"]
    rows = []
    for s in sections:
        status = {"ok": '<span class="pass">ran</span>',
                  "missing": '<span class="missing">not available</span>',
                  "failed": '<span class="fail">failed</span>'}[s["status"]]
        np_ = sum(c["pass"] for c in s["claims"])
        rows.append(f"<tr><td><a href=\"#{_e(s['name'])}\">{_e(s['title'])}</a></td>"
                    f"<td>{status}</td><td class=\"num\">{s['cases']}</td>"
                    f"<td class=\"num\">{s.get('resumed_cases', 0)}</td>"
                    f"<td class=\"num\">{s.get('failed_cases', 0)}</td>"
                    f"<td class=\"num\">{s['seconds']:.1f}</td>"
                    f"<td class=\"num\">{_secs(s.get('summary_seconds'))}</td>"
                    f"<td class=\"num\">{_secs(s.get('case_seconds'))}</td>"
                    f"<td class=\"num\">{np_}/{len(s['claims'])}</td></tr>")
    body.append("<table><caption>Sections and their wall times</caption><tr><th>section</th>"
                "<th>status</th><th>cases</th><th>resumed cases</th><th>failed cases</th><th>wall time (s)</th>"
                "<th>of which summary (s)</th><th>cases' run time (s)</th>"
                "<th>claims passed</th></tr>" + "".join(rows) + "</table>")
    if h.get("section_times"):
        body.append(f"<p>{_e(h['section_times'])}</p>")
    if h.get("cases_note"):
        body.append(f"<p>Cases: {_e(h['cases_note'])}.</p>")
    for s in sections:
        body.append(f'<h2 id="{_e(s["name"])}">{_e(s["title"])}</h2>')
        body.append(f"<p>Wall time {s['seconds']:.1f} s, {s['cases']} cases.</p>")
        if s["status"] != "ok":
            cls = "missing" if s["status"] == "missing" else "fail"
            word = "Not available" if s["status"] == "missing" else "This section failed"
            body.append(f'<p class="{cls}">{word}: {_e(s["message"])}</p>')
            if s.get("traceback"):
                body.append(f"<pre>{_e(s['traceback'])}</pre>")
            continue
        if s["claims"]:
            body.append(_claims(s["claims"]))
        for t in s["tables"]:
            body.append(_table(t["columns"], t["rows"], t.get("caption")))
        for f in s["figures"]:
            data = (f' Data: <a href="{_e(f["data"])}">{_e(pathlib.PurePath(f["data"]).name)}'
                    "</a>." if f.get("data") else "")
            body.append(f'<figure><img src="{_e(f["file"])}" alt="{_e(f["file"])}">'
                        f"<figcaption>{_e(f.get('caption', ''))}{data}</figcaption></figure>")
        if s["markdown"]:
            body.append(f"<p>{_e(s['markdown'])}</p>")
    foot = ('<p>Raw results: <a href="results.json">results.json</a>; summary: '
            '<a href="summary.md">summary.md</a>')
    if screenshot:
        foot += f'; this page rendered by headless chromium: <a href="{_e(screenshot)}">' \
                f"{_e(screenshot)}</a>"
    body.append(foot + ".</p></body></html>")
    return "\n".join(body) + "\n"


def write_index(out, header, sections, screenshot=None) -> pathlib.Path:
    """Write ``out/index.html`` and return its path."""
    path = pathlib.Path(out) / "index.html"
    path.write_text(page(header, sections, screenshot), encoding="utf-8")
    return path
