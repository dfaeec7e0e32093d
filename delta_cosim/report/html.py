"""``report.html``: one self-contained page per run or sweep, for reading in any browser offline.

The page is the run's (or sweep's) Markdown summary turned into HTML (its tables, the paper's
claims, the gains), then the metadata and the figures, embedded: PNGs as ``data:`` URIs, SVGs
inline. It loads nothing from anywhere (no scripts, fonts or style sheets from the network).
"""
from __future__ import annotations

import base64
import html
import json
import re
from pathlib import Path

#: File name of the page in a run or sweep folder.
REPORT_NAME = "report.html"

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", "DejaVu Sans", sans-serif; margin: 2em auto;
       max-width: 1100px; padding: 0 1em; color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
thead th { background: #f0f0f0; }
code { background: #f4f4f4; padding: 0 0.2em; }
figure { margin: 1.5em 0; }
figure img, figure svg { max-width: 100%; height: auto; }
figcaption { color: #555; font-size: 0.9em; }
pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; font-size: 0.8em; }
"""


def _inline(text: str) -> str:
    """Markdown's inline marks of our summaries (``**bold**``, ```code```) on escaped text."""
    text = html.escape(text.replace("\\|", "|"))
    text = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", text)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", text)


def _row(line: str) -> list[str]:
    """The cells of a Markdown table row (``\\|`` inside a cell is a literal bar)."""
    cells = re.split(r"(?<!\\)\|", line.strip().strip("|"))
    return [c.strip() for c in cells]


def _cell(text: str) -> str:
    """A table cell; numbers (and the dash of a missing one) align right."""
    number = re.fullmatch(r"[-+−]?[0-9.]+(e[-+]?[0-9]+)?%?|—", text.strip())
    return f'<td class="num">{_inline(text)}</td>' if number else f"<td>{_inline(text)}</td>"


def markdown_to_html(text: str) -> str:
    """The Markdown our summaries are written in (headings, tables, lists, paragraphs) as HTML."""
    out, lines, k = [], text.splitlines(), 0
    while k < len(lines):
        line = lines[k]
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            out.append(f"<h{level}>{_inline(line[level:].strip())}</h{level}>")
        elif line.startswith("|") and k + 1 < len(lines) and set(lines[k + 1].replace("|", "").strip()) <= set("-: "):
            header, k = _row(line), k + 2
            body = []
            while k < len(lines) and lines[k].startswith("|"):
                body.append(_row(lines[k]))
                k += 1
            head = "".join(f"<th>{_inline(c)}</th>" for c in header)
            rows = "".join("<tr>" + "".join(_cell(c) for c in row) + "</tr>" for row in body)
            out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
            continue
        elif line.startswith("- "):
            items = []
            while k < len(lines) and lines[k].startswith("- "):
                items.append(f"<li>{_inline(lines[k][2:])}</li>")
                k += 1
            out.append("<ul>" + "".join(items) + "</ul>")
            continue
        elif line.strip():
            out.append(f"<p>{_inline(line)}</p>")
        k += 1
    return "\n".join(out)


#: Bytes of a PNG encoded at a time (a multiple of 3: the pieces' base64 joins into the whole's).
_BASE64_PIECE = 3 * 2**16


def figure_parts(paths):
    """The figures among ``paths``, embedded, each as the pieces of one ``<figure>`` element (an
    iterable of strings per figure): each stem once, as inline SVG if drawn as SVG, else as a PNG
    ``data:`` URI encoded piece by piece (a PDF-only figure is named, not shown)."""
    by_stem: dict[str, dict[str, Path]] = {}
    for path in map(Path, paths):
        if path.suffix in (".png", ".svg", ".pdf"):
            by_stem.setdefault(path.stem, {})[path.suffix] = path
    for stem, files in by_stem.items():
        yield _figure_pieces(stem, files)


def _figure_pieces(stem: str, files: dict[str, Path]):
    yield f'<figure id="{html.escape(stem)}">'
    if ".svg" in files:
        svg = files[".svg"].read_text(encoding="utf-8")
        yield svg[svg.index("<svg"):]  # without the XML declaration and doctype
    elif ".png" in files:
        data = files[".png"].read_bytes()
        yield f'<img alt="{html.escape(stem)}" src="data:image/png;base64,'
        for start in range(0, len(data), _BASE64_PIECE):
            yield base64.b64encode(data[start:start + _BASE64_PIECE]).decode("ascii")
        yield '">'
    else:
        yield f"<p>(drawn as <code>{html.escape(files['.pdf'].name)}</code> only)</p>"
    yield f"<figcaption>{html.escape(stem)}</figcaption></figure>"


def figure_html(paths) -> str:
    """:func:`figure_parts` of ``paths`` as one string."""
    return "\n".join("".join(pieces) for pieces in figure_parts(paths))


def write_report(path: Path, title: str, summary_markdown: str, metadata: dict | None, figures) -> Path:
    """Write ``report.html``: the summary (Markdown, converted), the metadata and the figures.

    Written piece by piece: the embedded figures of a large sweep (their PNGs grow with the points
    drawn) are megabytes, and a page built whole would hold them several times over in memory."""
    meta = json.dumps(metadata or {}, indent=2, sort_keys=True, default=str)
    with Path(path).open("w", encoding="utf-8") as page:
        page.write(f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
                   f'<meta name="viewport" content="width=device-width, initial-scale=1"><link rel="icon" href="data:,">'
                   f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>\n"
                   f"{markdown_to_html(summary_markdown)}\n<h2>Figures</h2>\n")
        drawn = False
        for pieces in figure_parts(figures):
            page.write("\n" if drawn else "")
            page.writelines(pieces)
            drawn = True
        page.write(f"{'' if drawn else '<p>No figures.</p>'}\n<h2>Metadata</h2>\n<pre>{html.escape(meta)}</pre>\n</body></html>\n")
    return Path(path)
