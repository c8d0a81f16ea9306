"""The reproduction report: the paper's claims beside our computed numbers, and the figures.

The rows come from `design_claims` and `sweep_claims` (`Claim`, `claims.py`); `write_report` writes
``report.md``, ``index.html`` and ``claims.json`` into a report folder whose figures live in
``figures/``: a summary (the verdict in five sentences and the claim counts), a table of contents, the
claims grouped by the paper's sections, each shared explanation once as a numbered note, the notes, the
figures. The numbers are read from the files the report is built from, so the report and those files
cannot disagree (a test checks it).
"""
from __future__ import annotations

import html
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Mapping, Sequence

from orchestrator.results.export import atomic_open

from .claims import STATUS_MEANING, Claim
from .paper import AUTHORS, TITLE
from .summary import verdict

__all__ = ["Figure", "SECTIONS", "write_report"]


@dataclass(frozen=True)
class Figure:
    """A figure of the report: its title, what the paper's figure is, and the file stem under figures/."""

    title: str
    paper_figure: str
    stem: str  # relative to the report folder, without extension (e.g. "figures/fig12_mu_paper")


def _finite(value):
    """JSON has no inf/NaN: write them as null (a metric that never settled, or is undefined)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


#: The report's sections of claims, in the paper's order: (anchor, title, claim kinds).
SECTIONS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("uncertainty", "Sec. II: models and uncertainty", ("model_gain", "uncertainty_bound")),
    ("hinf-design", "Sec. III and V: the H∞ design", ("hinf_gamma", "wt_peak", "hinf_rp")),
    ("mu-design", "Sec. IV and V: μ-synthesis, reduction, the printed controllers",
     ("mu_history", "mu_order", "mu_reduced_rp", "printed_rp", "hf_gain")),
    ("digital-loop", "The 1 kHz digital loop (ours: the paper analyses continuous time only)", ("rp_sampled", "sensor_noise")),
    ("step-responses", "Sec. V, Figs. 9 and 11: the 0.1 rad steps on the 16 robots, started at the operating point "
     "(our reading of the paper's experiment)", ("step_size", "step_specs", "saturation_active", "effort_hf")),
    ("from-rest", "Sec. V from rest: the same steps once each robot has taken up its gravity residual in the loop",
     ("step_specs_settled",)),
    ("large-steps", "Sec. V with the largest steps the workspace allows (the paper says \"unit step\"), from rest",
     ("step_specs_large", "saturation_active_large")),
    ("pid", "Sec. V, Fig. 14: reduced μ against PID", ("pid_vs_mu",)),
)


#: Which section each of the paper's figures supports (the figure is drawn after that section's claims).
FIGURE_SECTIONS: Mapping[str, str] = {
    "Fig. 3": "uncertainty", "Fig. 4": "uncertainty", "Fig. 6": "hinf-design", "Fig. 7": "hinf-design",
    "Fig. 8": "hinf-design", "Fig. 10": "mu-design", "Fig. 12": "mu-design", "Fig. 13": "mu-design",
    "Fig. 9": "step-responses", "Fig. 11": "step-responses", "Fig. 14": "pid",
}


def figure_section(fig: Figure) -> str | None:
    """The anchor of the section whose claims ``fig`` supports (None: the closing "Figures" list).
    Figs. 9 and 11 of the from-rest and large-step studies go to those studies' sections."""
    number = fig.paper_figure.split(",")[0].strip()
    section = FIGURE_SECTIONS.get(number)
    if section == "step-responses":
        if "_settled" in fig.stem:
            return "from-rest"
        if "_large_step" in fig.stem:
            return "large-steps"
    return section


def _placed(groups, figures) -> tuple[dict[str, list[Figure]], list[Figure]]:
    """The figures per section shown in ``groups``, and the rest (for the closing list)."""
    present = {anchor for anchor, _, _ in groups}
    placed: dict[str, list[Figure]] = {}
    rest = []
    for fig in figures:
        section = figure_section(fig)
        if section in present:
            placed.setdefault(section, []).append(fig)
        else:
            rest.append(fig)
    return placed, rest


#: The headline table's rows (paper preset): (claim kind, controller prefix of the row or "").
HEADLINE: tuple[tuple[str, str], ...] = (
    ("hinf_gamma", ""), ("mu_history", ""), ("mu_reduced_rp", ""), ("rp_sampled", ""), ("printed_rp", ""),
    ("step_specs_settled", "MuReduced"), ("step_specs", "MuReduced"))


def _headline(claims: Sequence[Claim]) -> list[tuple[Claim, str]]:
    """(claim, its section's anchor) of the paper preset's headline rows, in `HEADLINE` order."""
    anchors = {kind: anchor for anchor, _, kinds in SECTIONS for kind in kinds}
    return [(c, anchors.get(kind, "other")) for kind, prefix in HEADLINE for c in claims
            if c.preset == "paper" and c.kind == kind and c.claim.startswith(prefix)]


def _headline_md(rows) -> str:
    lines = ["| claim | paper | ours | status | section |", "|---|---|---|---|---|"]
    for c, anchor in rows:
        cells = [c.claim, c.paper, c.ours, f"**{c.status}**", f"[rows](#{anchor})"]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(lines)


def _headline_html(rows) -> str:
    head = "".join(f"<th>{h}</th>" for h in ("claim", "paper", "ours", "status", "section"))
    body = "".join(f"<tr>{''.join(f'<td>{html.escape(x)}</td>' for x in (c.claim, c.paper, c.ours))}"
                   f"<td class='{c.status}'>{html.escape(c.status)}</td><td><a href='#{a}'>rows</a></td></tr>"
                   for c, a in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _summary_md(summary: Sequence[str]) -> list[str]:
    """Bullets ("- …") as one list, other items as paragraphs, blocks separated by one blank line."""
    out: list[str] = []
    for i, item in enumerate(summary):
        out.append(item)
        following = summary[i + 1] if i + 1 < len(summary) else None
        if not (item.startswith("- ") and following is not None and following.startswith("- ")):
            out.append("")
    return out


def _summary_html(summary: Sequence[str]) -> str:
    out, bullets = [], []
    for item in list(summary) + [""]:
        if item.startswith("- "):
            bullets.append(f"<li>{html.escape(item[2:])}</li>")
            continue
        if bullets:
            out.append(f"<ul>{''.join(bullets)}</ul>")
            bullets = []
        if item:
            out.append(f"<p>{html.escape(item)}</p>")
    return "".join(out)


def _grouped(claims: Sequence[Claim]) -> list[tuple[str, str, list[Claim]]]:
    """(anchor, title, claims) per section; kinds no section names go to a last 'Other' section."""
    known = {k for _, _, kinds in SECTIONS for k in kinds}
    groups = [(anchor, title, [c for c in claims if c.kind in kinds]) for anchor, title, kinds in SECTIONS]
    rest = [c for c in claims if c.kind not in known]
    if rest:
        groups.append(("other", "Other claims", rest))
    return [g for g in groups if g[2]]


def _numbered_notes(groups) -> dict[str, int]:
    """Each shared explanation, numbered in the order the report first uses it."""
    order = [note for _, _, rows in groups for c in rows for note in c.notes]
    return {note: i for i, note in enumerate(dict.fromkeys(order), start=1)}


def _why_md(c: Claim, notes: Mapping[str, int]) -> str:
    refs = ", ".join(f"[{notes[n]}](#note-{notes[n]})" for n in c.notes)
    return c.reason + (f" (note {refs})" if refs else "")


def _why_html(c: Claim, notes: Mapping[str, int]) -> str:
    refs = ", ".join(f"<a href='#note-{notes[n]}'>[{notes[n]}]</a>" for n in c.notes)
    return html.escape(c.reason) + (f" (note {refs})" if refs else "")


def _markdown_table(claims: Sequence[Claim], notes: Mapping[str, int]) -> str:
    lines = ["| preset | claim | paper | ours | status | why |", "|---|---|---|---|---|---|"]
    for c in claims:
        cells = [c.preset, c.claim, c.paper, c.ours, f"**{c.status}**", _why_md(c, notes)]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(lines)


def _html_table(claims: Sequence[Claim], notes: Mapping[str, int]) -> str:
    head = "".join(f"<th>{h}</th>" for h in ("preset", "claim", "paper", "ours", "status", "why"))
    rows = []
    for c in claims:
        cells = "".join(f"<td>{html.escape(x)}</td>" for x in (c.preset, c.claim, c.paper, c.ours))
        rows.append(f"<tr>{cells}<td class='{c.status}'>{html.escape(c.status)}</td><td>{_why_html(c, notes)}</td></tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _anchor(text: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in text.lower()).strip("-")


_CSS = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #ccc;padding:4px 6px;vertical-align:top}
th{background:#eee}td.reproduced{background:#dfd}td.better{background:#dff}td.differs{background:#fdd}
td.ours{background:#eef}
figure{margin:1.5em 0}img{max-width:100%}figcaption{font-size:0.9em;color:#555}"""


def _markdown(title, summary, groups, notes, details, figures, toc, headline=()) -> str:
    md = [f"# {title}", "", '<a id="summary"></a>', "", "## Summary", ""] + _summary_md(summary)
    if headline:
        md += ['<a id="headline"></a>', "", "## Headline numbers: the paper's and ours", "", _headline_md(headline), ""]
    md += ["## Contents", ""] + [f"- [{t}](#{a})" for a, t in toc] + [""]
    placed, figures = _placed(groups, figures)
    for anchor, heading, rows in groups:
        md += [f'<a id="{anchor}"></a>', "", f"## {heading}", "", _markdown_table(rows, notes), ""]
        md += [line for fig in placed.get(anchor, ()) for line in _figure_md(fig)]
    if notes:
        md += ['<a id="shared-notes"></a>', "", "## Notes shared by several claims", ""]
        md += [line for note, number in notes.items() for line in (f'<a id="note-{number}"></a>[{number}] {note}', "")]
    if details:
        md += ['<a id="notes"></a>', "", "## Notes", ""] + [line for p in details for line in (p, "")]
    if figures:
        md += ['<a id="figures"></a>', "", "## Figures", ""]
    for fig in figures:
        md += _figure_md(fig)
    return "\n".join(md) + "\n"


def _figure_md(fig: Figure) -> list[str]:
    return [f"### {fig.title} ({fig.paper_figure})", "", f"![{fig.title}]({fig.stem}.png)", "",
            f"[PDF]({fig.stem}.pdf)", ""]


def _figure_html(fig: Figure) -> str:
    return (f"<figure id='{_anchor(fig.stem)}'><img src='{fig.stem}.png' alt='{html.escape(fig.title)}'>"
            f"<figcaption>{html.escape(fig.title)} ({html.escape(fig.paper_figure)}) — "
            f"<a href='{fig.stem}.pdf'>PDF</a></figcaption></figure>")


def _html(title, summary, groups, notes, details, figures, toc, headline=()) -> str:
    body = [f"<h1>{html.escape(title)}</h1>", "<h2 id='summary'>Summary</h2>", _summary_html(summary)]
    if headline:
        body += ["<h2 id='headline'>Headline numbers: the paper's and ours</h2>", _headline_html(headline)]
    body += ["<h2>Contents</h2><ul>" + "".join(f"<li><a href='#{a}'>{html.escape(t)}</a></li>" for a, t in toc)
            + "</ul>"]
    placed, figures = _placed(groups, figures)
    for anchor, heading, rows in groups:
        body += [f"<h2 id='{anchor}'>{html.escape(heading)}</h2>", _html_table(rows, notes)]
        body += [_figure_html(fig) for fig in placed.get(anchor, ())]
    if notes:
        body.append("<h2 id='shared-notes'>Notes shared by several claims</h2>")
        body += [f"<p id='note-{n}'>[{n}] {html.escape(note)}</p>" for note, n in notes.items()]
    if details:
        body += ["<h2 id='notes'>Notes</h2>", *(f"<p>{html.escape(p)}</p>" for p in details)]
    if figures:
        body.append("<h2 id='figures'>Figures</h2>")
    body += [_figure_html(fig) for fig in figures]
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{_CSS}</style></head><body>{''.join(body)}</body></html>\n")


def write_report(report_dir: str | Path, claims: Sequence[Claim], figures: Sequence[Figure], *,
                 title: str = f"eyecosim: reproduction of {AUTHORS}, {TITLE}", intro: Sequence[str] = (),
                 details: Sequence[str] = (), revision: str | None = None) -> list[Path]:
    """Write report.md, index.html and claims.json into ``report_dir`` (each atomically).

    Layout: title, summary (the verdict computed from the claims, then ``intro`` and the status legend),
    a table of contents with anchors, the claims grouped by the paper's sections (each row points to
    the shared notes it uses, printed once below the tables), the notes (``details``), the figures.
    The summary's five sentences are bullets, followed by the headline table (the paper's headline
    numbers beside ours, each row linking to its section) and, if given, the git ``revision``.
    """
    report_dir = Path(report_dir)
    report_dir.mkdir(parents=True, exist_ok=True)
    legend = "Statuses: " + "; ".join(f"{k} — {v}" for k, v in STATUS_MEANING.items()) + "."
    summary = [*verdict(claims), *intro, legend] + ([f"Built from git revision {revision}."] if revision else [])
    groups = _grouped(claims)
    notes = _numbered_notes(groups)
    headline = _headline(claims)
    toc = [("summary", "Summary")] + ([("headline", "Headline numbers")] if headline else [])
    toc += [(anchor, heading) for anchor, heading, _ in groups]
    toc += [("shared-notes", "Notes shared by several claims")] if notes else []
    toc += [("notes", "Notes")] if details else []
    toc += [("figures", "Figures")] if _placed(groups, figures)[1] else []
    parts = (title, summary, groups, notes, details, figures, toc, headline)
    written = []
    for name, text in (("report.md", _markdown(*parts)), ("index.html", _html(*parts)),
                       ("claims.json", json.dumps([_finite(asdict(c)) for c in claims], indent=1, allow_nan=False)
                        + "\n")):
        with atomic_open(report_dir / name, "w", encoding="utf-8") as handle:
            handle.write(text)
        written.append(report_dir / name)
    return written
