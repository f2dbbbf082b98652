"""Self-contained HTML: inline CSS, figures and videos as base64 data URIs, nothing fetched from anywhere
(videos may instead sit in a folder beside the page, see :mod:`handprior.report.drilldown`).

An inline script marks every ``<img>`` with ``data-decoded="yes"`` (or ``"no"``) once the page has loaded, and
the ``<html>`` element with ``data-images-checked`` = the number of images, so a headless browser can tell
that every figure decoded. Heatmap cells are links to ``#cell-…`` (:func:`cell_anchor`); the script opens the
drill-down panel of that id (on a click and on a page opened at such an address), starts loading its videos,
and marks every ``<video>`` with ``data-ready-state`` once it has data. The findings-at-a-glance table
(``#glance-table``) is filtered by its two selects (``#glance-verdict``, ``#glance-policy``); a click on a
``tr.finding`` row, or an address ``#finding-…``, unfolds the ``tr.prose`` row after it. ``@media print`` lays the
page out for A4.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
from dataclasses import dataclass, field

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 0; color: #1d1d1f;
       background: #fafafa; line-height: 1.45; }
header { background: #1f3b5c; color: #fff; padding: 18px 32px; }
header h1 { margin: 0 0 4px 0; font-size: 24px; }
header p { margin: 2px 0; font-size: 14px; opacity: 0.9; }
nav { background: #e9eef4; padding: 8px 32px; font-size: 13px; border-bottom: 1px solid #cfd8e3; display: flex;
      flex-wrap: wrap; gap: 4px 16px; }
nav a { color: #1f3b5c; text-decoration: none; white-space: nowrap; }
main { max-width: 1500px; margin: 0 auto; padding: 8px 32px 48px 32px; }
section { background: #fff; border: 1px solid #dde3ea; border-radius: 6px; margin: 18px 0; padding: 6px 22px 16px; }
h2 { font-size: 19px; color: #1f3b5c; border-bottom: 1px solid #e3e8ee; padding-bottom: 4px; }
h3 { font-size: 15px; margin: 16px 0 6px 0; }
p.note { color: #5c6670; font-size: 13px; }
p.missing { color: #8a5a00; background: #fff7e6; border-left: 3px solid #f0ad4e; padding: 6px 10px; }
figure { margin: 10px 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eef1f4; }
figcaption { font-size: 13px; color: #5c6670; }
div.scroll { overflow-x: auto; max-width: 100%; }
table { border-collapse: collapse; font-size: 13px; margin: 8px 0 12px 0; }
caption { text-align: left; font-weight: 600; padding: 4px 0; white-space: nowrap; }
th, td { border: 1px solid #dde3ea; padding: 3px 8px; text-align: right; white-space: nowrap; }
th { background: #f1f4f8; white-space: normal; vertical-align: bottom; }
td.key, th.key { text-align: left; }
td.avg { background: #f7f7f2; font-weight: 600; }
tr.rule td { border-top: 2px solid #8a99ab; }
td[title] { cursor: help; text-decoration: underline dotted #9aa5b1; }
details { margin: 8px 0; }
summary { cursor: pointer; color: #1f3b5c; font-size: 14px; }
pre { background: #f6f8fa; padding: 10px; font-size: 12px; overflow-x: auto; max-height: 420px; }
ul.findings li { margin: 6px 0; }
span.verdict { display: inline-block; min-width: 108px; font-size: 12px; font-weight: 600; padding: 1px 6px;
               border-radius: 3px; margin-right: 8px; text-align: center; }
span.supported { background: #d9f2dd; color: #1e6b2c; }
span.contradicted { background: #fbdcdc; color: #9b1c1c; }
span.absent { background: #ece3f7; color: #4b2a73; }
span.not_testable { background: #eeeeee; color: #444444; }
span.inconclusive { background: #fff0cc; color: #7a5200; }
span.measured { background: #e3ecf7; color: #1f3b5c; }
video { width: 320px; margin: 4px 8px 4px 0; image-rendering: pixelated; background: #000; }
div.heatmap { position: relative; display: inline-block; max-width: 100%; }
div.heatmap img { display: block; }
a.cell-link { position: absolute; }
a.cell-link:hover, a.cell-link:focus { outline: 2px solid #1f3b5c; background: rgba(31, 59, 92, 0.12); }
div.drill { display: none; border: 2px solid #1f3b5c; border-radius: 6px; padding: 4px 14px 10px; margin: 10px 0; }
div.drill.open, div.drill:target { display: block; }
div.drill video { width: 400px; }
svg.activity { vertical-align: middle; background: #f6f8fa; }
div.filters { font-size: 13px; margin: 6px 0; }
p.headline { font-size: 15px; background: #f1f6fb; border-left: 3px solid #1f3b5c; padding: 6px 10px; }
div.filters select { margin: 0 12px 0 4px; }
table.glance tr.question th { background: #e9eef4; text-align: left; font-size: 13px; }
table.glance tr.finding { cursor: pointer; }
table.glance tr.finding:hover, table.glance tr.finding.open { background: #f1f6fb; }
table.glance tr.prose td { white-space: normal; max-width: 1100px; background: #fbfcfd; font-size: 13px; }
table.glance span.verdict { min-width: 90px; margin: 0; }
ul.diagnosis li { margin: 5px 0; }
ul.diagnosis code, pre.commands { white-space: pre-wrap; }
td.significant { background: #fde8c8; font-weight: 600; }
@page { size: A4; margin: 12mm 10mm; }
@media print {
  body { background: #fff; font-size: 10pt; line-height: 1.3; }
  header { background: none; color: #000; padding: 0 0 6px 0; border-bottom: 2px solid #1f3b5c; }
  nav, div.filters, a.cell-link, video, p.note { display: none; }
  main { max-width: none; padding: 0; }
  section { border: none; border-radius: 0; padding: 0; margin: 0 0 10px 0; }
  h2 { font-size: 13pt; break-after: avoid; }
  h3 { break-after: avoid; }
  figure, table, tr, pre { break-inside: avoid; }
  figure img { max-width: 100% !important; max-height: 240mm; }
  div.scroll { overflow: visible; }
  table { font-size: 7.5pt; width: 100%; }
  th, td { padding: 1px 4px; white-space: normal; }
  caption { white-space: normal; }
  table.glance tr.prose { display: table-row; }
  table.glance tr.prose td { font-size: 7.5pt; color: #333; }
  details > *:not(summary) { display: none; }
  span.verdict, td.significant, th, tr.question th { print-color-adjust: exact; -webkit-print-color-adjust: exact; }
}
"""

SCRIPT = """
window.addEventListener("load", function () {
  var images = document.images;
  for (var i = 0; i < images.length; i++) {
    images[i].setAttribute("data-decoded", images[i].complete && images[i].naturalWidth > 0 ? "yes" : "no");
  }
  document.documentElement.setAttribute("data-images-checked", String(images.length));
  var filters = document.querySelectorAll("#glance-verdict, #glance-policy");
  for (var k = 0; k < filters.length; k++) filters[k].addEventListener("change", filterGlance);
  var rows = document.querySelectorAll("tr.finding");
  for (var r = 0; r < rows.length; r++) rows[r].addEventListener("click", function () { toggleProse(this); });
  openCell();
});
function toggleProse(row, open) {
  var prose = row.nextElementSibling;
  if (!prose || !prose.classList.contains("prose")) return;
  var show = open === undefined ? prose.hidden : open;
  prose.hidden = !show;
  row.classList.toggle("open", show);
}
function filterGlance() {
  var verdict = document.getElementById("glance-verdict").value;
  var policy = document.getElementById("glance-policy").value;
  var shown = 0, groups = document.querySelectorAll("table.glance tbody");
  for (var g = 0; g < groups.length; g++) {
    var rows = groups[g].querySelectorAll("tr.finding"), any = false;
    for (var i = 0; i < rows.length; i++) {
      var ok = (!verdict || rows[i].getAttribute("data-verdict") === verdict) &&
               (!policy || rows[i].getAttribute("data-policies").indexOf("|" + policy + "|") >= 0);
      rows[i].hidden = !ok;
      if (!ok) toggleProse(rows[i], false);
      if (ok) { shown++; any = true; }
    }
    groups[g].hidden = !any;
  }
  document.getElementById("glance-count").textContent = shown + " of " +
    document.querySelectorAll("tr.finding").length + " findings";
}
function openCell() {
  var panel = location.hash.length > 1 ? document.getElementById(location.hash.slice(1)) : null;
  if (panel && panel.classList.contains("finding")) { panel.hidden = false; toggleProse(panel, true); return; }
  if (!panel || !panel.classList.contains("drill")) return;
  var open = document.querySelectorAll("div.drill.open");
  for (var i = 0; i < open.length; i++) open[i].classList.remove("open");
  panel.classList.add("open");
  var videos = panel.querySelectorAll("video");
  for (var j = 0; j < videos.length; j++) {
    if (videos[j].preload !== "auto") { videos[j].preload = "auto"; videos[j].load(); }
  }
  panel.scrollIntoView();
}
window.addEventListener("hashchange", openCell);
document.addEventListener("loadeddata", function (event) {
  if (event.target.tagName === "VIDEO") event.target.setAttribute("data-ready-state", String(event.target.readyState));
}, true);
"""


@dataclass(frozen=True)
class Cell:
    """A table cell: its text, an optional tooltip and CSS class."""

    text: str
    title: str = ""
    css: str = ""


@dataclass(frozen=True)
class Section:
    """One ``<section id=...>`` of the report; ``data`` is what ``report.json`` gets under the same id."""

    id: str
    title: str
    body: str
    data: dict = field(default_factory=dict)
    available: bool = True


def escape(text: object) -> str:
    return html.escape(str(text), quote=True)


def paragraph(text: str, css: str = "") -> str:
    return f'<p class="{css}">{escape(text)}</p>' if css else f"<p>{escape(text)}</p>"


def missing(text: str) -> str:
    """A paragraph saying what a section lacks."""
    return paragraph(text, "missing")


def heading(text: str) -> str:
    return f"<h3>{escape(text)}</h3>"


def bullet_list(items: list[str], css: str = "") -> str:
    """``items`` are HTML already."""
    return f'<ul class="{css}">' + "".join(f"<li>{item}</li>" for item in items) + "</ul>"


def table(header: list[str], rows: list[list[str | Cell]], caption: str = "", keys: int = 1,
          rules: set[int] = frozenset()) -> str:
    """A table; the first ``keys`` columns are left-aligned labels; rows whose index is in ``rules`` start a
    new block (a rule above them)."""
    head = "".join(f'<th class="key">{escape(h)}</th>' if i < keys else f"<th>{escape(h)}</th>"
                   for i, h in enumerate(header))
    body = []
    for r, row in enumerate(rows):
        cells = []
        for i, value in enumerate(row):
            cell = value if isinstance(value, Cell) else Cell(str(value))
            css = " ".join(c for c in (cell.css, "key" if i < keys else "") if c)
            attributes = (f' class="{css}"' if css else "") + (f' title="{escape(cell.title)}"' if cell.title else "")
            cells.append(f"<td{attributes}>{escape(cell.text)}</td>")
        rule = ' class="rule"' if r in rules else ""
        body.append(f"<tr{rule}>{''.join(cells)}</tr>")
    caption_html = f"<caption>{escape(caption)}</caption>" if caption else ""
    return (f'<div class="scroll"><table>{caption_html}<thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table></div>")


def cell_anchor(policy: str, pose: str) -> str:
    """The element id of the drill-down panel of heatmap cell (policy, pose): safe for any names."""
    return "cell-" + hashlib.sha256(json.dumps([policy, pose]).encode()).hexdigest()[:12]


def figure(png: bytes, alt: str, caption: str = "", max_width: int | None = None) -> str:
    """An embedded PNG; ``max_width`` (CSS pixels) shrinks an image made elsewhere at a large size. A PNG that
    knows its heatmap cells (``png.cells``, :class:`handprior.report.figures.HeatmapPNG`) gets a link over each
    cell to that cell's drill-down panel."""
    data = base64.b64encode(png).decode("ascii")
    caption_html = f"<figcaption>{escape(caption)}</figcaption>" if caption else ""
    style = f' style="max-width:{max_width}px"' if max_width else ""
    image = f'<img alt="{escape(alt)}"{style} src="data:image/png;base64,{data}">'
    cells = getattr(png, "cells", ())
    if cells:
        links = "".join(
            f'<a class="cell-link" href="#{cell_anchor(policy, pose)}" title="{escape(f"{policy} · {pose}: episodes")}"'
            f' style="left:{100 * x:.3f}%;top:{100 * y:.3f}%;width:{100 * w:.3f}%;height:{100 * h:.3f}%"></a>'
            for (pose, policy), (x, y, w, h) in cells)
        image = f'<div class="heatmap">{image}{links}</div>'
    return f"<figure>{image}{caption_html}</figure>"


def video(mp4: bytes | str, caption: str, preload: str = "metadata") -> str:
    """A video: ``mp4`` bytes are embedded, a string is the file's address relative to the page."""
    source = f"data:video/mp4;base64,{base64.b64encode(mp4).decode('ascii')}" if isinstance(mp4, bytes) else mp4
    return (f'<figure style="display:inline-block"><video controls muted preload="{escape(preload)}" '
            f'src="{escape(source)}"></video><figcaption>{escape(caption)}</figcaption></figure>')


def details(summary: str, body: str, open_: bool = False) -> str:
    return f"<details{' open' if open_ else ''}><summary>{escape(summary)}</summary>{body}</details>"


def preformatted(text: str) -> str:
    return f"<pre>{escape(text)}</pre>"


def page(title: str, subtitle: list[str], sections: list[Section]) -> str:
    """The whole document: header, a navigation bar to every section, the sections, the image check."""
    nav = "".join(f'<a href="#{escape(s.id)}">{escape(s.title)}</a>' for s in sections)
    body = "".join(
        f'<section id="{escape(s.id)}" data-available="{"yes" if s.available else "no"}">'
        f"<h2>{escape(s.title)}</h2>{s.body}</section>"
        for s in sections
    )
    lines = "".join(f"<p>{escape(line)}</p>" for line in subtitle)
    return (
        "<!DOCTYPE html>\n"
        f'<html lang="en"><head><meta charset="utf-8"><title>{escape(title)}</title>'
        f'<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<style>{CSS}</style><script>{SCRIPT}</script></head>"
        f"<body><header><h1>{escape(title)}</h1>{lines}</header><nav>{nav}</nav><main>{body}</main></body></html>\n"
    )
