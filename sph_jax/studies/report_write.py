"""Markdown tables and figures of ``studies.report`` (``report.md``, ``centrelines_re*.png``,
``vortex_centres.png``)."""

from __future__ import annotations

import html
import os
import re as regex

import numpy as np

from ..analysis.plotting import finish, subplots
from ..analysis.references import ghia

__all__ = ["write_report", "plot_report_centrelines", "plot_vortex_centres", "markdown_to_html"]

_STYLE = {"sph_jax thesis": ("C1", "--"), "sph_jax modern": ("C0", "-")}


def _f(x, fmt="{:.4f}"):
    return "-" if x is None else fmt.format(x)


def _vortex_md(re, vt):
    labs = [lab for lab, _, _ in vt["own"]]
    head = "| source | x_c | y_c | " + " | ".join(f"{lab} %x | %y" for lab in labs) + " |"
    lines = [f"**Table {vt['table']} (Re = {re:g})**: primary vortex centre; % difference "
             "= \\|ref - own\\| / ref x 100.", "", head, "|" + "---|" * (3 + 2 * len(labs))]
    for lab, x, y in vt["own"]:
        lines.append(f"| **{lab}** | **{x:.4f}** | **{y:.4f}** |" + " |" * (2 * len(labs)))
    for src, x, y, d in vt["refs"]:
        cells = " | ".join(f"{d[lab][0]:.2f} | {d[lab][1]:.2f}" for lab in labs)
        lines.append(f"| {src} | {x:.4f} | {y:.4f} | {cells} |")
    cells = " | ".join(f"**{vt['mean'][lab][0]:.2f}** | **{vt['mean'][lab][1]:.2f}**"
                       for lab in labs)
    lines.append(f"| mean over the references | | | {cells} |")
    return "\n".join(lines)


def _deviation_md(dt):
    labs = list(dt["values"])
    coord = "y" if dt["component"] == "u" else "x"
    head = (f"| point | {coord} | reference | " + " | ".join(f"{lab} | dev" for lab in labs)
            + " |")
    lines = [f"**Table {dt['table']}**: {dt['component']} on {dt['line']}, reference "
             f"{dt['reference']}; absolute deviations.", "", head,
             "|" + "---|" * (3 + 2 * len(labs))]
    for i, (p, r) in enumerate(zip(dt["position"], dt["reference_value"])):
        cells = " | ".join(f"{dt['values'][lab][i]:.5f} | {dt['deviation'][lab][i]:.5f}"
                           for lab in labs)
        lines.append(f"| {i + 1} | {p:.4f} | {r:.5f} | {cells} |")
    for stat in ("mean", "max"):
        cells = " | ".join(f" | **{dt[stat][lab]:.5f}**" for lab in labs)
        lines.append(f"| {stat} | | | {cells.strip()} |".replace("|  |", "| |"))
    return "\n".join(lines)


def _summary_md(summary):
    lines = ["| Re | method | x_c | y_c | vortex %x | %y | centreline dev mean | max | "
             "particles | steps | wall s |", "|" + "---|" * 11]
    for r in summary:
        lines.append(
            f"| {r['re']:g} | {r['label']} | {r['vortex_centre'][0]:.4f} | "
            f"{r['vortex_centre'][1]:.4f} | {r['vortex_pct_x']:.2f} | {r['vortex_pct_y']:.2f} | "
            f"{_f(r['dev_mean'])} | {_f(r['dev_max'])} | {r['particles']} | "
            f"{_f(r['steps'], '{}')} | {_f(r['wall_s'], '{:.0f}')} |")
    return "\n".join(lines)


def plot_report_centrelines(path, re, cases, dts):
    """u(y) on x = 0.5 and v(x) on y = 0.5: both schemes, references, the thesis's values."""
    fig, ax = subplots(1, 2, figsize=(11, 4.8))
    for s, c in cases.items():
        col, ls = _STYLE.get(f"sph_jax {s}", ("k", "-"))
        f = c["fine"]
        ax[0].plot(f["u"], f["s"], ls, color=col, label=f"sph_jax {s} (nx {c['nx']})")
        ax[1].plot(f["s"], f["v"], ls, color=col, label=f"sph_jax {s} (nx {c['nx']})")
    for d in dts:
        k = 0 if d["component"] == "u" else 1
        p, r, t = d["position"], d["reference_value"], d["values"]["thesis (published)"]
        xy = (lambda a, b: (b, a)) if k == 0 else (lambda a, b: (a, b))
        ax[k].plot(*xy(p, r), "ko", mfc="none", label=d["reference"])
        ax[k].plot(*xy(p, t), "rx", label="thesis (published)")
    if float(re) == 100.0:
        g = ghia(100)
        ax[0].plot(g["u"][1], g["u"][0], "s", color="C2", mfc="none", ms=5, label="Ghia 1982")
        ax[1].plot(g["v"][0], g["v"][1], "s", color="C2", mfc="none", ms=5, label="Ghia 1982")
    ax[0].set(xlabel="u / U", ylabel="y / L", title=f"u on x = 0.5, Re = {re:g}")
    ax[1].set(xlabel="x / L", ylabel="v / U", title=f"v on y = 0.5, Re = {re:g}")
    finish(fig, ax, path, dpi=110, fontsize=8)


def plot_vortex_centres(path, rep):
    """x_c and y_c against Re: references, the published thesis and both schemes."""
    fig, ax = subplots(1, 2, figsize=(11, 4.2))
    res = [float(r) for r in rep["res"]]
    pos = np.arange(len(res))
    for k in (0, 1):
        for i, re in enumerate(res):
            vt = rep["vortex"][re]
            ax[k].plot([i] * len(vt["refs"]), [r[1 + k] for r in vt["refs"]], "k.", alpha=0.5,
                       label="references" if i == 0 else None)
        for lab, mk in (("thesis (published)", "rx"), ("sph_jax thesis", "C1^"),
                        ("sph_jax modern", "C0o")):
            vals = [next((o[1 + k] for o in rep["vortex"][re]["own"] if o[0] == lab), np.nan)
                    for re in res]
            ax[k].plot(pos, vals, mk, mfc="none", label=lab)
        ax[k].set_xticks(pos, [f"{r:g}" for r in res])
        ax[k].set(xlabel="Re", ylabel=["x_c", "y_c"][k], title="primary vortex centre")
        ax[k].grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def write_report(out, rep):
    """Write ``report.md`` and its figures into ``out``."""
    lines = ["# Cavity validation report: the seed thesis's chapter 6, both schemes", ""]
    nx = {s: rep["cases"][float(rep["res"][0])][s]["nx"] for s in rep["schemes"]}
    samp = ("SPH interpolation (Shepard-normalised, walls with their mirrored no-slip velocity)"
            if rep["sampling"] == "sph" else
            "the thesis's method (section 6.2): fluid particles in a strip of width dx about "
            "the centreline, pooled over the averaged frames, least-squares polynomial of "
            "degree 8, evaluated at the references' positions")
    lines += [f"Schemes: {', '.join(f'{s} (nx = {n})' for s, n in nx.items())}; float64; "
              f"{'quick (coarse) variant; ' if rep['quick'] else ''}"
              f"total wall time {rep['wall_s']:.0f} s on this machine.",
              f"Centreline values at the reference positions: {samp}. Vortex centre: the "
              "stagnation point of the time-averaged interpolated velocity.",
              "Re = 0 is run at Re = 1e-3 (Stokes flow). Run rules: the `sph_jax.jobs.cavity` "
              "docstring.",
              "", "## Summary", "", _summary_md(rep["summary"]), "",
              "Vortex %x, %y: mean over the thesis's reference rows of the % difference. "
              "Centreline deviation: over every reference position of the Re (u and v tables).",
              "", "![vortex centres](vortex_centres.png)", ""]
    lines += ["## Notes on the references", "",
              "- Every % difference and absolute deviation is recomputed from the printed "
              "values. The thesis's printed deviation is not \\|thesis - reference\\| at "
              + ", ".join(f"Table {t} point {p}" for t, p in rep["deviation_slips"])
              + " (arithmetic slips); its Table 4 prints 7.33 % for Marques e Doricio (3) in "
              "x_c, where \\|0.5032 - 0.4930\\| / 0.5032 is 2.03 %."]
    other = {"sph": "the thesis's strip fit", "strip": "SPH interpolation"}[rep["sampling"]]
    for re in rep["res"]:
        per = rep["cases"][float(re)]
        parts = []
        for s, c in per.items():
            alt = c.get("tables_other_sampling") or {}
            d = [np.abs(np.asarray(alt[t["table"]]) - t["reference_value"])
                 for t in rep["deviation"][float(re)] if t["table"] in alt]
            if d:
                parts.append(f"{s} {np.mean(np.concatenate(d)):.4f}")
        if parts:
            lines.append(f"- Re = {float(re):g}: mean centreline deviation with {other} "
                         f"instead: {', '.join(parts)}.")
    for re, checks in rep.get("reference_check", {}).items():
        for c in checks:
            lines.append(f"- Re = {float(re):g}, Table {c['table']} ({c['component']}): "
                         f"{c['reference']} differs from {c.get('against', 'Ghia et al. 1982')}"
                         f" (local cubic interpolation) by {c['mean']:.4f} on average, "
                         f"{c['max']:.4f} at most: a solution on that profile deviates from "
                         "this reference by about as much.")
    lines.append("")
    plot_vortex_centres(os.path.join(out, "vortex_centres.png"), rep)
    for re in rep["res"]:
        re = float(re)
        lines += [f"## Re = {re:g}", "", _vortex_md(re, rep["vortex"][re]), ""]
        for s, c in rep["cases"][re].items():
            lines.append(f"- sph_jax {s}: nx = {c['nx']}, c0 = {c['c0_factor']:.4g} U, "
                         f"dt = {c['dt']:.4g}, {c['n_steps']} steps to t = "
                         f"{c['t_end_run']:.3g} T, {c['wall_s']:.0f} s; {c['message']}")
        lines.append("")
        dts = rep["deviation"][re]
        if dts:
            name = f"centrelines_re{re:g}.png"
            plot_report_centrelines(os.path.join(out, name), re, rep["cases"][re], dts)
            lines += [f"![centrelines Re = {re:g}]({name})", ""]
            for d in dts:
                lines += [_deviation_md(d), ""]
    text = "\n".join(lines) + "\n"
    with open(os.path.join(out, "report.md"), "w") as fh:
        fh.write(text)
    with open(os.path.join(out, "report.html"), "w") as fh:
        fh.write(markdown_to_html(text))


def _inline(s):
    s = html.escape(s.replace("\\|", "|"), quote=False)
    s = regex.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", s)
    return regex.sub(r"`(.+?)`", r"<code>\1</code>", s)


def markdown_to_html(text):
    """The subset of Markdown ``write_report`` emits (headings, tables, images, lists,
    paragraphs, bold, code) as one self-contained HTML page (images by relative path)."""
    out = ["<!doctype html><html><head><meta charset='utf-8'><title>sph_jax report</title>",
           "<style>body{font-family:sans-serif;max-width:1200px;margin:auto}"
           "table{border-collapse:collapse;font-size:13px;margin:8px 0}"
           "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}"
           "td:first-child{text-align:left}</style></head><body>"]
    rows: list[str] = []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            cells = [c.strip() for c in regex.split(r"(?<!\\)\|", line.strip())[1:-1]]
            if not all(set(c) <= {"-"} for c in cells):
                tag = "th" if not rows else "td"
                rows.append("<tr>" + "".join(f"<{tag}>{_inline(c)}</{tag}>" for c in cells)
                            + "</tr>")
            continue
        if rows:
            out.append("<table>" + "".join(rows) + "</table>")
            rows = []
        m = regex.match(r"!\[(.*)\]\((.*)\)", line)
        if m:
            out.append(f"<p><img src='{html.escape(m[2])}' alt='{html.escape(m[1])}' "
                       "style='max-width:100%'></p>")
        elif line.startswith("#"):
            k = len(line) - len(line.lstrip("#"))
            out.append(f"<h{k}>{_inline(line[k:].strip())}</h{k}>")
        elif line.startswith("- "):
            out.append(f"<li>{_inline(line[2:])}</li>")
        elif line.strip():
            out.append(f"<p>{_inline(line)}</p>")
    return "\n".join(out + ["</body></html>"]) + "\n"
