"""index.html: a study on one static page (no server, no scripts; opens from the file system).

The table, the figures, and per combination each seed's `flight.png` with links to its `flight.mp4`
(when the cell was filmed), `metrics.json` and `config.json`. Every target is relative to the page and
linked only when it exists, so the folder can be moved, zipped or served as it is.
"""

from __future__ import annotations

import html
from pathlib import Path
from urllib.parse import quote

from mjlearn.core.fileio import atomic_write
from mjlearn.experiments.study_table import TABLE_COLUMNS, axis_text, failure_reason

STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: left; }
th { background: #f0f0f0; }
tr.fails td.success { color: #b00; }
figure { margin: 0.5em 0; }
img.figure { max-width: 100%; border: 1px solid #ddd; }
.cells { display: flex; flex-wrap: wrap; gap: 0.6em; }
.cell { width: 260px; font-size: 0.8em; }
.cell img { width: 260px; border: 1px solid #ddd; }
.failed { color: #b00; }
code { background: #f4f4f4; padding: 0.1em 0.3em; }
"""


def _link(folder: Path, name: str, file: str, text: str) -> str:
    if not (folder / "cells" / name / file).is_file():
        return ""
    return f'<a href="cells/{quote(name)}/{quote(file)}">{html.escape(text)}</a>'


def _cell_html(folder: Path, record: dict) -> str:
    name, metrics = record["name"], record["metrics"]
    if failure_reason(metrics) is None:
        verdict = f"success, RMS {metrics['pos_rms_m'] * 100:.2f} cm"
    elif "error" in metrics:
        verdict = f'<span class="failed">error: {html.escape(metrics["error"])}</span>'
    else:
        verdict = (
            f'<span class="failed">failed ({html.escape(str(failure_reason(metrics)))}) after '
            f"{metrics.get('seconds_aloft', 0.0):.2f} s</span>"
        )
    picture = ""
    if (folder / "cells" / name / "flight.png").is_file():
        src = f"cells/{quote(name)}/flight.png"
        picture = f'<a href="{src}"><img src="{src}" alt="flight of {html.escape(name)}" loading="lazy"></a>'
    video = _link(folder, name, "flight.mp4", "flight.mp4") or "no video"
    links = " · ".join(
        filter(
            None,
            [
                video,
                _link(folder, name, "metrics.json", "metrics"),
                _link(folder, name, "config.json", "config"),
            ],
        )
    )
    return (
        f'<figure class="cell" id="{html.escape(name)}">{picture}<figcaption>seed {record["seed"]}: '
        f"{verdict}<br>{links}</figcaption></figure>"
    )


def page(
    folder: Path,
    title: str,
    command: str | None,
    header: list[str],
    table: list[list[str]],
    rows: list[dict],
    cell_records: list[dict],
    figures: list[str],
) -> str:
    """The page's HTML: `header`/`table` are the table's text cells, one list per row of `rows`."""
    by_name = {r["name"]: r for r in cell_records}
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = []
    for index, (row, texts) in enumerate(zip(rows, table)):
        css = "" if row["success"] == row["seeds"] else ' class="fails"'
        tds = [f"<td>{html.escape(t)}</td>" for t in texts]
        tds[0] = f'<td><a href="#row{index}">{html.escape(texts[0])}</a></td>'  # to its cells
        success = len(texts) - len(TABLE_COLUMNS)  # the success column follows the axes
        tds[success] = f'<td class="success">{html.escape(texts[success])}</td>'
        body.append(f"<tr{css}>{''.join(tds)}</tr>")
    images = "".join(
        f'<figure><img class="figure" src="{quote(f)}" alt="{html.escape(f)}"></figure>' for f in figures
    )
    sections = []
    for index, row in enumerate(rows):
        label = ", ".join(f"{k}={axis_text(v)}" for k, v in row["axes"].items()) or "all cells"
        cells = "".join(_cell_html(folder, by_name[name]) for name in row["cells"])
        sections.append(
            f'<section id="row{index}"><h3>{html.escape(label)}: {row["success"]}/{row["seeds"]}</h3>'
            f'<div class="cells">{cells}</div></section>'
        )
    command_html = f"<p>Command: <code>{html.escape(command)}</code></p>" if command else ""
    return (
        '<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>"
        f"<h1>{html.escape(title)}</h1>{command_html}"
        f"<p>{len(cell_records)} cells in {len(rows)} combinations. Files: "
        '<a href="results.json">results.json</a> · <a href="table.md">table.md</a></p>'
        f'<h2>Results</h2><table id="results"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'
        f"<h2>Figures</h2>{images}<h2>Cells</h2>{''.join(sections)}</body></html>\n"
    )


def write_page(
    folder: Path, title: str, command: str | None, header, table, rows, cell_records, figures
) -> Path:
    """Write index.html into `folder` atomically."""
    path = folder / "index.html"
    with atomic_write(path, "w") as handle:
        handle.write(page(folder, title, command, header, table, rows, cell_records, figures))
    return path
