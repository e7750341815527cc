"""The reproduction report: the finished runs of a sweep against the paper's Figures 4-9 and numbers.

``write_report(OUT)`` reads every finished run ``OUT/runs/<name>/`` (those with ``run.json``; dot-directories
and unfinished runs are ignored) and writes ``OUT/report/``: ``figure4.png`` .. ``figure9.png``, and
``report.md`` and ``report.html`` with the same sections. It works on any subset of methods, schedules and
runs: the sections of a task without runs are left out, and a figure whose inputs are absent is replaced by a
line saying why. Every comparison with the paper
(:mod:`ferl.analysis.paper_values`) carries a verdict computed from the numbers.

Command line: ``python -m ferl.analysis.report OUT``.
"""

from __future__ import annotations

import html
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from ferl import tasks
from ferl.analysis import extended
from ferl.analysis import paper_values as pv
from ferl.analysis.report_parts import (
    is_paper_setting,
    label,
    method_key,
    section,
)
from ferl.experiments import results

REPORT_DIR = "report"
TITLE = "ferl reproduction report: Elfwing, Uchibe & Doya (2013), scaled FERL"


@dataclass
class Run:
    """A finished run directory: its ``run.json`` summary; per-episode records read when asked for."""

    path: Path
    summary: dict

    @property
    def name(self):
        return self.path.name

    @property
    def config(self):
        return self.summary["config"]

    @property
    def task(self):
        return self.config["task"]

    @property
    def method(self):
        return self.config["method"]

    @property
    def seed(self):
        return int(self.config["seed"])

    @property
    def schedule(self):
        return (float(self.config["tau0"]), float(self.config["tauk"]))

    @property
    def episodes(self):
        """All per-episode columns (read on each access: a full sweep's episodes do not fit in memory)."""
        return results.read_episodes(self.path / results.EPISODES_FILE)

    def column(self, name):
        """One per-episode column (``reward``, ``steps``, ...) as a NumPy array."""
        return results.read_episodes(self.path / results.EPISODES_FILE, columns=[name])[name]

    @property
    def n_episodes(self):
        done = self.summary.get("episodes_done")
        return int(done) if done is not None else int(self.column("reward").size)

    def load(self):
        """The run with its environment and learned model rebuilt (``ferl.experiments.train.load_run``)."""
        from ferl.experiments.train import load_run

        return load_run(self.path)


def load_runs(out_dir):
    """``(runs, problems)``: the finished runs under ``OUT/runs`` and a line per directory left out."""
    from ferl.experiments.sweep import scan_runs

    finished, unfinished = scan_runs(out_dir)
    return [Run(path, summary) for path, summary in finished], [reason for _, reason in unfinished]


def overview_section(runs, problems):
    counts = Counter((r.task, r.method) for r in runs)
    rows = []
    for (task, method), n in sorted(counts.items(), key=lambda kv: (kv[0][0], method_key(kv[0][1]))):
        members = [r for r in runs if (r.task, r.method) == (task, method)]
        settings = {extended.setting(r) for r in members}
        eps = sorted({r.n_episodes for r in members})
        rows.append(
            [
                task,
                label(method),
                str(n),
                str(len(settings)),
                ", ".join(f"{e:,}" for e in eps),
                str(sum(bool(r.summary.get("diverged")) for r in members)),
            ]
        )
    table = {
        "caption": "Finished runs",
        "headers": ["task", "method", "runs", "schedules / goal settings", "episodes per run", "diverged"],
        "rows": rows,
    }
    from_data = {t.name for t in tasks.TASKS.values() if hasattr(t.env_class, "data_source")}  # not simulated
    sources = sorted({str(r.summary.get("data_source", "?")) for r in runs if r.task in from_data})
    versions = sorted({str(r.summary.get("ferl_version", "?")) for r in runs})
    code = sorted({str(r.summary.get("ferl_source_sha256", "not recorded"))[:12] for r in runs})
    text = [
        f"{len(runs)} finished runs; ferl version(s): {', '.join(versions)}; "
        f"source (ferl_source_sha256, first 12 digits): {', '.join(code)}."
    ]
    if sources:
        text.append("Digit images from: " + "; ".join(sources) + ".")
    text += [f"Left out: {p}" for p in problems]
    others = sum(not is_paper_setting(r) for r in runs)
    if others:
        text.append(
            f"{others} runs at other hidden nodes K or scale Z than their method's own: in the scale study "
            "section only."
        )
    with_runs = [t for t in tasks.TASKS.values() if t.paper_sections and any(r.task == t.name for r in runs)]
    without = [t.title for t in tasks.TASKS.values() if t.paper_sections and t not in with_runs]
    if with_runs and without:
        shown = " and ".join(f"{t.title} ({t.paper_figures})" for t in with_runs)
        missing = "the other task has" if len(without) == 1 else f"{', '.join(without)} have"
        text.append(f"Only the {shown} sections: {missing} no runs here.")
    text.append(
        f"The paper has {pv.GRID_RUNS.value} gridworld runs per method and schedule (3 x 9 schedules) "
        f"and {pv.ROBOT_RUNS.value} robot runs per method and goal setting."
    )
    return section("Runs in this report", text, tables=[table, compute_table(runs)])


def compute_table(runs):
    """Per task and method: the learning time and steps of the runs, and the CPUs they ran on; with a CPU
    time column when runs record ``cpu_seconds`` (runs of older versions do not; wall time counts pauses
    and the time lost to other work, CPU time does not), so older reports are drawn as they were."""
    any_cpu = any(r.summary.get("cpu_seconds") is not None for r in runs)
    rows = []
    for task, method in sorted({(r.task, r.method) for r in runs}, key=lambda k: (k[0], method_key(k[1]))):
        members = [r for r in runs if (r.task, r.method) == (task, method)]
        wall = sum(float(r.summary.get("wall_seconds") or 0.0) for r in members)
        steps = sum(int(r.summary.get("total_steps") or 0) for r in members)
        cpus = sorted({str((r.summary.get("provenance") or {}).get("cpu", "not recorded")) for r in members})
        row = [task, label(method), f"{wall / 3600:.2f} h"]
        if any_cpu:
            row.append(_cpu_time(members))
        rows.append(row + [f"{steps:,}", f"{steps / wall:,.0f}" if wall > 0 else "-", "; ".join(cpus)])
    headers = ["task", "method", "learning time"] + (["CPU time"] if any_cpu else [])
    return {
        "caption": "Compute: learning time summed over runs (one core each), steps, CPU",
        "headers": headers + ["steps", "steps/s", "CPU (run.json provenance)"],
        "rows": rows,
    }


def _cpu_time(members):
    """The summed ``cpu_seconds`` of the runs that record it, in hours, with how many those are."""
    recorded = [float(r.summary["cpu_seconds"]) for r in members if r.summary.get("cpu_seconds") is not None]
    if not recorded:
        return "not recorded"
    text = f"{sum(recorded) / 3600:.2f} h"
    return text if len(recorded) == len(members) else f"{text} ({len(recorded)} of {len(members)} runs)"


def notes_section(path):
    """The paragraphs of the Markdown file ``path`` as a report section."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"notes file {path}: cannot read ({exc})") from None
    paragraphs = [p.strip() for p in text.split("\n\n") if p.strip()]
    return section("Notes on this study", paragraphs)


def build_sections(runs, figure_dir=None):
    """The report's sections; PNGs go into ``figure_dir`` (``None``: numbers only, no figures).

    The sections of a task (digit floor: Figures 4-6 and the success rates; robot: Figures 7-9) are left out
    when the runs hold none of that task. The paper's figures use the runs at K = 20 and their method's own
    Z (``report_parts.is_paper_setting``); the others are in the scale study section
    (:mod:`ferl.analysis.extended`), which appears when there are such runs, as does the extended
    comparison when there are runs of methods beyond the paper's three.
    """
    everything = runs
    runs = [r for r in everything if is_paper_setting(r)]
    sections = []
    for spec in tasks.TASKS.values():  # the paper's sections of each task with runs (Task.paper_sections)
        if any(r.task == spec.name for r in runs):
            sections += [tasks.load(ref)(runs, figure_dir) for ref in spec.paper_sections]
    for task in tasks.TASKS:
        if extended.has_new_methods([r for r in runs if r.task == task]):
            sections.append(extended.extended_section(runs, figure_dir, task))
    if extended.has_scale_study(everything):
        sections.append(extended.scale_section(everything, figure_dir))
    return sections


def differences_section(runs, sections=None):
    """Every comparison whose ferl value is not where the paper's is (the sensitivity hook).

    ``sections`` are the report's sections when already built; otherwise they are computed from ``runs``
    without drawing figures. Nothing is tuned here: this only lists the gaps.
    """
    sections = build_sections(runs) if sections is None else sections
    rows = []
    for sec in sections:
        for table in sec["tables"]:
            if not table.get("comparison"):
                continue
            for quantity, paper, ours, verdict, where in table["rows"]:
                if not verdict.startswith(pv.MATCHES) and verdict != "no ferl data":
                    rows.append(
                        [sec["title"].split(":")[0], quantity.strip(" …"), paper, ours, verdict, where]
                    )
    text = [
        "Every comparison above whose verdict is not 'matches'. Nothing was tuned toward the paper: the "
        "likely causes are tested by sensitivity sweeps instead (for plain FERL on the digit floor: "
        "`ferl sweep gridworld-sensitivity`, which varies one at a time the step "
        "size, the reading of the weight variance, the trace type, the hidden nodes and the horizon; "
        "results and reading in docs/sensitivity.md)."
    ]
    if not rows:
        text.append("None: every compared value matches the paper.")
    table = {
        "caption": "Differences",
        "headers": ["figure", "quantity", "paper", "ferl", "verdict", "§"],
        "rows": rows,
    }
    return section("Where ferl differs from the paper", text, tables=[table] if rows else [])


def paper_values_section():
    rows = []
    named = []
    for name, value in vars(pv).items():
        if isinstance(value, pv.PaperValue):
            named.append((name, value))
        elif isinstance(value, dict) and value and all(isinstance(v, pv.PaperValue) for v in value.values()):
            named.extend((f"{name}[{key!r}]", v) for key, v in value.items())
    seen = set()
    for name, value in named:
        if id(value) in seen:
            continue
        seen.add(id(value))
        shown = str(value.value)
        rows.append([name, shown if len(shown) <= 90 else shown[:87] + "...", value.section, value.quote])
    table = {
        "caption": "Constants of ferl.analysis.paper_values",
        "headers": ["name", "value", "§", "sentence"],
        "rows": rows,
    }
    return section("The paper's numbers used here", tables=[table])


# --- rendering ---------------------------------------------------------------------------------------------
def _md_cell(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


def to_markdown(sections, title=TITLE):
    out = [f"# {title}", ""]
    for sec in sections:
        out += [f"## {sec['title']}", ""]
        if sec["skipped"]:
            out += [f"*Skipped: {sec['skipped']}.*", ""]
            continue
        if sec["figure"]:
            out += [f"![{sec['title']}]({Path(sec['figure']).name})", ""]
        for paragraph in sec["text"]:
            out += [paragraph, ""]
        for table in sec["tables"]:
            out += [f"**{table['caption']}**", ""]
            out.append("| " + " | ".join(_md_cell(h) for h in table["headers"]) + " |")
            out.append("|" + "---|" * len(table["headers"]))
            out += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in table["rows"]]
            out.append("")
    return "\n".join(out)


_CSS = """body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em;line-height:1.4}
table{border-collapse:collapse;margin:.5em 0 1.5em;font-size:.9em}th,td{border:1px solid #bbb;padding:3px 7px;
text-align:left;vertical-align:top}th{background:#eee}td.ok{background:#e3f6e3}td.off{background:#fbe9d9}
img{max-width:100%;border:1px solid #ddd}.row{display:flex;flex-wrap:wrap;gap:1.5em;align-items:flex-start}
.skip{color:#a33;font-style:italic}"""


def _html_table(table):
    e = html.escape
    head = "".join(f"<th>{e(str(h))}</th>" for h in table["headers"])
    verdict_col = table["headers"].index("verdict") if "verdict" in table["headers"] else None
    body = []
    for row in table["rows"]:
        cells = []
        for i, c in enumerate(row):
            cls = ""
            if i == verdict_col:
                cls = ' class="ok"' if str(c).startswith(pv.MATCHES) else ' class="off"'
            cells.append(f"<td{cls}>{e(str(c))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><caption><b>{e(table['caption'])}</b></caption><tr>{head}</tr>{''.join(body)}</table>"


def to_html(sections, title=TITLE):
    e = html.escape
    out = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{e(title)}</title>",
        f"<style>{_CSS}</style></head><body><h1>{e(title)}</h1>",
    ]
    for sec in sections:
        out.append(f"<h2>{e(sec['title'])}</h2>")
        if sec["skipped"]:
            out.append(f"<p class='skip'>Skipped: {e(sec['skipped'])}.</p>")
            continue
        out += [f"<p>{e(p)}</p>" for p in sec["text"]]
        out.append("<div class='row'>")
        if sec["figure"]:
            name = Path(sec["figure"]).name
            out.append(f"<figure><img src='{e(name)}' alt='{e(sec['title'])}'></figure>")
        out.append("<div>" + "".join(_html_table(t) for t in sec["tables"]) + "</div></div>")
    out.append("</body></html>")
    return "\n".join(out)


def write_report(out_dir, notes=None) -> dict[str, Path]:
    """Write ``OUT/report/`` from the finished runs of ``out_dir``; return the files written by name.

    Names: ``markdown``, ``html`` and ``figure4`` .. ``figure9`` for the figures that could be drawn.
    ``notes``: a Markdown file whose paragraphs become a section "Notes on this study" after the overview
    (how long the study took, on what machine, at which commit). Raises ``ValueError`` when ``out_dir``
    holds no finished run or the notes cannot be read.
    """
    out_dir = Path(out_dir)
    runs, problems = load_runs(out_dir)
    if not runs:
        raise ValueError(f"{out_dir}: no finished runs (no {out_dir / 'runs'}/<name>/{results.RUN_FILE})")
    report_dir = out_dir / REPORT_DIR
    report_dir.mkdir(parents=True, exist_ok=True)
    body = build_sections(runs, report_dir)
    sections = [
        overview_section(runs, problems),
        *([notes_section(notes)] if notes is not None else []),
        *body,
        differences_section(runs, body),
        paper_values_section(),
    ]
    files = {Path(s["figure"]).stem: Path(s["figure"]) for s in body if s["figure"]}
    files["markdown"] = report_dir / "report.md"
    files["html"] = report_dir / "report.html"
    results.atomic_write_bytes(files["markdown"], to_markdown(sections).encode())
    results.atomic_write_bytes(files["html"], to_html(sections).encode())
    return files


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m ferl.analysis.report OUT", file=sys.stderr)
        return 2
    try:
        files = write_report(argv[0])
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name, path in files.items():
        print(f"{name}: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
