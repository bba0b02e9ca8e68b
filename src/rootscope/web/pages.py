"""The server-rendered pages: plain HTML, every value escaped, and ``static/app.js`` for the live parts."""

from __future__ import annotations

import math
from html import escape

_ORDER_NOTE = "coloured by root order: 1 brown, 2 orange, 3 blue, 4+ green"


def _num(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return str(int(v)) if float(v).is_integer() else f"{float(v):.4g}"
    return escape(str(v))


def _page(title: str, body: str, scripts: tuple = ()) -> str:
    tags = "".join(f'<script src="/static/{escape(s)}"></script>' for s in scripts)
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{escape(title)} - rootscope</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="stylesheet" href="/static/app.css"></head>
<body><header><a href="/" class="brand">rootscope</a> <span>{escape(title)}</span></header>
<main>{body}</main>{tags}<script src="/static/app.js"></script></body></html>"""


def _chat_panel(plant_ids: list) -> str:
    ids = ",".join(plant_ids)
    return f"""<section class="chat" id="chat" data-plants="{escape(ids)}">
<h2>Ask the analyst</h2>
<form id="chat-form"><input id="question" name="question" autocomplete="off"
 placeholder="What is the total root length?" size="60"> <button id="ask" type="submit">Ask</button></form>
<div id="answer" class="answer"></div>
<div id="verdict" class="verdict"></div>
<ul id="citations" class="citations"></ul>
</section>"""


def _plant_links(job: dict) -> str:
    return " ".join(
        f'<a class="plant-link" href="/plants/{escape(p)}">{escape(p)}</a>' for p in job.get("plants") or []
    )


def index(jobs: list, plants: list, columns: list) -> str:
    job_rows = "".join(
        f'<tr data-job="{escape(j["id"])}" data-status="{escape(j["status"])}"><td>{escape(j["id"])}</td>'
        f"<td>{escape(j['filename'])}</td><td class='status'>{escape(j['status'])}</td>"
        f"<td class='stage'>{_plant_links(j) or escape(j['stage'])}</td>"
        f"<td><progress max='1' value='{j['progress']:.2f}'></progress></td>"
        f"<td class='error'>{escape(j['error'] or '')}</td>"
        f"<td class='warning'>{escape(j.get('warnings') or '')}</td></tr>"
        for j in jobs[:50]
    )
    head = "".join(f'<th data-sort="{i + 3}">{escape(c)}</th>' for i, c in enumerate(columns))
    rows = "".join(
        f'<tr data-plant="{escape(p["id"])}"><td><input type="checkbox" class="pick" value="{escape(p["id"])}"></td>'
        f'<td><a href="/plants/{escape(p["id"])}">{escape(p["id"])}</a></td><td>{escape(p["name"])}</td>'
        + "".join(f"<td>{_num(p['traits'].get(c))}</td>" for c in columns)
        + f"<td>{escape(p['units'])}</td></tr>"
        for p in plants
    )
    body = f"""
<section><h2>Upload scans or RSML</h2>
<form id="upload-form"><input type="file" id="files" name="files" multiple>
<button id="upload" type="submit">Upload</button></form>
<p class="hint">PLY, PCD, XYZ/TXT/CSV, PTS, LAS/LAZ, NPY or RSML; one job per file.</p></section>
<section><h2>Jobs</h2><table id="jobs"><thead><tr><th>job</th><th>file</th><th>status</th><th>stage</th>
<th>progress</th><th>error</th><th>warnings</th></tr></thead><tbody>{job_rows}</tbody></table></section>
<section><h2>Plants</h2>
<p><a href="/api/plants.csv" id="csv">CSV export</a> &middot;
<button id="compare" type="button">Compare selected</button></p>
<table id="plants" class="sortable"><thead><tr><th></th><th data-sort="1">id</th><th data-sort="2">name</th>
{head}<th>units</th></tr></thead><tbody>{rows}</tbody></table></section>"""
    return _page("scans and plants", body)


def _traits_table(trait_rows: list, record: dict) -> str:
    rows = "".join(
        f'<tr data-field="{escape(n)}"><td>{escape(n)}</td><td class="num">{_num(v)}</td><td>{escape(u)}</td></tr>'
        for n, v, u in trait_rows
    )
    plaus = (record.get("plausibility") or {}).get("verdict")
    extra = f"<p>Plausibility: <b>{escape(str(plaus))}</b></p>" if plaus else ""
    return f"""<table id="traits"><thead><tr><th>trait</th><th>value</th><th>unit</th></tr></thead>
<tbody>{rows}</tbody></table>{extra}"""


def _roots_table(roots: list) -> str:
    if not roots:
        return "<p>No roots.</p>"
    cols = [c for c in roots[0] if c != "units"]
    head = "".join(f'<th data-sort="{i}">{escape(c)}</th>' for i, c in enumerate(cols))
    body = "".join("<tr>" + "".join(f"<td>{_num(r.get(c))}</td>" for c in cols) + "</tr>" for r in roots)
    return f'<table id="roots" class="sortable"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def plant(p: dict, trait_rows: list, roots: list, downloads: dict) -> str:
    pid = escape(p["id"])
    links = " &middot; ".join(
        f'<a href="/api/plants/{pid}/files/{escape(k)}" download="{escape(n)}">{escape(k.upper())}</a>'
        for k, n in downloads.items()
    )
    body = f"""
<h1>{escape(p["name"])} <small>({pid}, from {escape(p["kind"])})</small></h1>
<div class="grid"><section><h2>3D view</h2>
<div id="view" data-plant="{pid}" class="view"></div><p class="hint">{_ORDER_NOTE}; drag to turn, scroll to zoom.</p>
</section><section><h2>Traits</h2>{_traits_table(trait_rows, p["record"])}
<h2>Downloads</h2><p id="downloads">{links}</p></section></div>
{_chat_panel([p["id"]])}
<section><h2>Roots ({len(roots)})</h2>{_roots_table(roots)}</section>"""
    return _page(f"plant {p['id']}", body, scripts=("plotly.min.js",))


def compare(plants: list, trait_rows: dict) -> str:
    names = []
    for p in plants:
        for n, _, _ in trait_rows[p["id"]]:
            if n not in names:
                names.append(n)
    values = {p["id"]: {n: (v, u) for n, v, u in trait_rows[p["id"]]} for p in plants}
    head = "".join(
        f'<th><a href="/plants/{escape(p["id"])}">{escape(p["id"])}</a> {escape(p["name"])}</th>' for p in plants
    )
    rows = ""
    for n in names:
        cells = "".join(
            f"<td class='num'>{_num(values[p['id']].get(n, (None, ''))[0])} "
            f"{escape(values[p['id']].get(n, (None, ''))[1])}</td>"
            for p in plants
        )
        rows += f'<tr data-field="{escape(n)}"><td>{escape(n)}</td>{cells}</tr>'
    body = f"""<h1>Comparison of {len(plants)} plants</h1>
<table id="traits"><thead><tr><th>trait</th>{head}</tr></thead><tbody>{rows}</tbody></table>
<p class="hint">In the analyst's answer plant 1 is the first column, plant 2 the second...</p>
{_chat_panel([p["id"] for p in plants])}"""
    return _page("comparison", body)
