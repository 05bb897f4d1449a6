"""`report.html`: one self-contained page on a results folder.

The page holds the claims of Theorem 1 checked against the run (consensus, boundedness and, in
case C2, convergence to the root's `gamma`, each with its measured figure), the communication
graph with its root and case, the paper's assumptions checked on the resolved scenario, the
metrics, the solver's statistics, every figure (embedded as data URIs), the variables of
`trajectory.nc` and the resolved scenario text. For a sweep's folder (`mascot sweep`) it holds
the runs completed, the axes, the best points by each kept metric, the failed points with
their reasons and the sweep's figures. It loads nothing: no scripts, fonts or files beside it.
"""

from __future__ import annotations

import base64
import html
import json
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ._errors import MascotError
from ._io import write_file

__all__ = ["report_html", "write_report"]

REPORT = "report.html"
# figures in the order a reader looks for them; others follow by name
_ORDER = ("x1", "x2", "states", "spread", "controls", "nussbaum", "topology", "ensemble_spread")
_MIME = {"png": "image/png", "svg": "image/svg+xml"}
_LIST = 8  # list entries shown in the metrics table before "... (k in all)"

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto;
       max-width: 1100px; padding: 0 1em; color: #1b1b1b; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.8em; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.92em; }
th, td { border: 1px solid #d0d0d0; padding: 0.25em 0.6em; text-align: left;
         vertical-align: top; }
th { background: #f2f2f2; }
td.num { font-family: ui-monospace, Menlo, Consolas, monospace; }
.pass { color: #11691f; font-weight: bold; }
.fail { color: #a40e0e; font-weight: bold; }
.warn { color: #8a5a00; font-weight: bold; }
.sub { color: #555; }
pre { background: #f7f7f7; border: 1px solid #ddd; padding: 0.8em; overflow-x: auto;
      font-size: 0.85em; }
figure { margin: 1em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { color: #555; font-size: 0.9em; }
"""


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _g(x: Any) -> str:
    if isinstance(x, bool) or x is None:
        return {True: "yes", False: "no", None: "-"}[x]
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def _short(value: Any) -> str:
    """A metric value as text; long lists shortened."""
    if isinstance(value, list):
        flat = value
        if value and isinstance(value[0], list):
            flat = [f"[{', '.join(_g(v) for v in row)}]" for row in value]
        else:
            flat = [_g(v) for v in value]
        head = ", ".join(flat[:_LIST])
        return f"[{head}, ... ({len(flat)} in all)]" if len(flat) > _LIST else f"[{head}]"
    if isinstance(value, Mapping):
        return json.dumps(value, sort_keys=False)[:300]
    return _g(value)


def _table(rows: list[tuple[str, str]], head: tuple[str, str] = ("quantity", "value")) -> str:
    body = "".join(f"<tr><th>{_e(k)}</th><td class='num'>{_e(v)}</td></tr>" for k, v in rows)
    return f"<table><tr><th>{_e(head[0])}</th><th>{_e(head[1])}</th></tr>{body}</table>"


def _mark(holds: bool) -> str:
    return (
        "<span class='pass'>&#10004; pass</span>"
        if holds
        else ("<span class='fail'>&#10008; fail</span>")
    )


def _claims_section(metrics: Mapping[str, Any]) -> str:
    if "members" in metrics:
        claims = _ensemble_claims(metrics)
    else:
        from ._metrics import claims as run_claims

        claims = [(c.statement, c.measured, c.holds) for c in run_claims(dict(metrics))]
    rows = "".join(
        f"<tr><td>{_e(s)}</td><td class='num'>{_e(m)}</td><td>{_mark(h)}</td></tr>"
        for s, m, h in claims
    )
    return (
        "<h2 id='claims'>The paper's claims, checked</h2>"
        "<table><tr><th>claim (Theorem 1)</th><th>measured</th><th>outcome</th></tr>"
        f"{rows}</table>"
    )


def _ensemble_claims(m: Mapping[str, Any]) -> list[tuple[str, str, bool]]:
    def q(name: str) -> dict[str, Any]:
        return m.get(name) or {}

    def s(x: Any) -> str:
        return "-" if x is None else f"{_g(x)} s"

    fs, st, pu = q("final_spread"), q("settling_time"), q("peak_abs_u")
    settled = m.get("settled")
    count = "" if settled is None else f"{settled} of {m.get('members')} members settle; "
    return [
        (
            "the outputs reach consensus in every member (objective (ii))",
            f"{count}final spread median {_g(fs.get('q50'))}, 95 % {_g(fs.get('q95'))}; "
            f"settling time median {s(st.get('q50'))}, 95 % {s(st.get('q95'))}",
            settled == m.get("members") if settled is not None else st.get("q95") is not None,
        ),
        (
            "every closed-loop signal stays bounded in every member (objective (i))",
            f"{m.get('completed')} of {m.get('members')} members completed; peak |u| median "
            f"{_g(pu.get('q50'))}, 95 % {_g(pu.get('q95'))}",
            m.get("completed") == m.get("members"),
        ),
    ]


def _graph_section(metrics: Mapping[str, Any], figures: dict[str, str]) -> str:
    case = metrics.get("case")
    rows = []
    if case is not None:
        rows.append(
            (
                "case",
                f"{case}: "
                + (
                    "one root (agent hears nobody)"
                    if case == "C2"
                    else "every agent has a neighbour"
                ),
            )
        )
    if metrics.get("root") is not None:
        rows.append(("root", f"agent {metrics['root']}"))
    if metrics.get("gamma_root") is not None:
        rows.append(("gamma of the root", _g(metrics["gamma_root"])))
    part = _table(rows) if rows else ""
    if "topology" in figures:
        part += _figure("topology", figures.pop("topology"))
    return f"<h2 id='graph'>Communication graph</h2>{part}"


def _checks_section(scenario_text: str | None) -> str:
    head = "<h2 id='assumptions'>Assumptions of the paper</h2>"
    if scenario_text is None:
        return head + "<p class='sub'>No scenario.toml in the folder: not checked.</p>"
    from ._scenario._check import check_document
    from ._scenario._toml import parse_text

    try:
        report = check_document(
            parse_text(scenario_text, source="scenario.toml"), source="scenario.toml"
        )
    except MascotError as err:
        return head + f"<p class='fail'>The scenario could not be checked: {_e(err)}</p>"
    rows = []
    for line in report.lines:
        text = line.strip()
        for tag, cls, word in (
            ("[ok]", "pass", "holds"),
            ("[FAIL]", "fail", "fails"),
            ("[warn]", "warn", "warning"),
        ):
            if text.startswith(tag):
                label, _, rest = text[len(tag) :].strip().partition(": ")
                rows.append(
                    f"<tr><td>{_e(label)}</td><td>{_e(rest)}</td>"
                    f"<td><span class='{cls}'>{_e(word)}</span></td></tr>"
                )
    table = (
        "<table><tr><th>condition</th><th>finding</th><th>outcome</th></tr>"
        + "".join(rows)
        + "</table>"
    )
    verdict = "all assumptions hold" if report.ok else f"{len(report.failures)} failed"
    return (
        head
        + f"<p>Checked on the resolved scenario: <b>{_e(verdict)}</b>.</p>"
        + table
        + f"<details><summary>full check</summary><pre>{_e(report.text)}</pre></details>"
    )


def _metrics_section(metrics: Mapping[str, Any]) -> str:
    skip = {"solver", "x0", "xi0", "random_initial_values", "failed"}
    rows = [(k, _short(v)) for k, v in metrics.items() if k not in skip]
    return f"<h2 id='metrics'>Metrics</h2>{_table(rows, ('metric', 'value'))}"


def _solver_section(metrics: Mapping[str, Any]) -> str:
    solver = metrics.get("solver")
    if not isinstance(solver, Mapping):
        return ""
    rows = [(k, _short(v)) for k, v in solver.items()]
    return f"<h2 id='solver'>Solver statistics</h2>{_table(rows, ('statistic', 'value'))}"


def _figure(name: str, uri: str) -> str:
    return (
        f'<figure><img src="{_e(uri)}" alt="{_e(name)}">'
        f"<figcaption>{_e(name)}</figcaption></figure>"
    )


def _figures(folder: Path) -> dict[str, str]:
    """`{stem: data URI}`: each figure's PNG, or its SVG where there is no PNG."""
    found: dict[str, Path] = {}
    for ext in ("svg", "png"):  # a PNG replaces an SVG of the same name
        for p in sorted(folder.glob(f"*.{ext}")):
            found[p.stem] = p
    order = {name: k for k, name in enumerate(_ORDER)}
    out = {}
    for stem in sorted(found, key=lambda s: (order.get(s, len(order)), s)):
        p = found[stem]
        data = base64.b64encode(p.read_bytes()).decode("ascii")
        out[stem] = f"data:{_MIME[p.suffix[1:]]};base64,{data}"
    return out


def _dataset_section(folder: Path) -> str:
    path = folder / "trajectory.nc"
    if not path.is_file():
        return ""
    import xarray as xr

    try:
        with xr.open_dataset(path, engine="netcdf4", decode_timedelta=False) as ds:
            dims = ", ".join(f"{k} = {v}" for k, v in ds.sizes.items())
            rows = [
                (
                    str(name),
                    f"({', '.join(map(str, var.dims))})"
                    + (f" [{var.attrs['units']}]" if "units" in var.attrs else "")
                    + (f" {var.attrs['long_name']}" if "long_name" in var.attrs else ""),
                )
                for name, var in ds.variables.items()
            ]
    except (OSError, ValueError) as err:
        return f"<h2 id='data'>trajectory.nc</h2><p class='fail'>unreadable: {_e(err)}</p>"
    return f"<h2 id='data'>trajectory.nc</h2><p>Dimensions: {_e(dims)}</p>" + _table(
        rows, ("variable", "dimensions, units, name")
    )


def _description(scenario_text: str | None) -> str:
    if scenario_text is None:
        return ""
    try:
        value = tomllib.loads(scenario_text).get("description", "")
    except tomllib.TOMLDecodeError:
        return ""
    return value if isinstance(value, str) else ""


def report_html(folder: str | os.PathLike[str]) -> str:
    """The text of `report.html` for the results folder `folder`.

    **Arguments:**

    - `folder`: a folder written by `mascot run`, `mascot reproduce` or `mascot ensemble`
        (it needs `metrics.json`; `scenario.toml`, `trajectory.nc` and the figures are used
        where present).

    **Returns:** the HTML page. Raises [`mascot.MascotError`][] when `folder` holds no
    readable `metrics.json`.
    """
    folder = Path(folder)
    mpath = folder / "metrics.json"
    if not mpath.is_file() and (folder / "sweep.json").is_file():
        return _sweep_report(folder)
    if not mpath.is_file():
        raise MascotError(
            f"{folder}: is not a results folder (no metrics.json or sweep.json); give a folder "
            "written by mascot run, reproduce, ensemble or sweep"
        )
    try:
        metrics = json.loads(mpath.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise MascotError(f"{mpath}: cannot read: {err}") from None
    if not isinstance(metrics, dict):
        raise MascotError(f"{mpath}: is not a table of metrics")
    spath = folder / "scenario.toml"
    scenario_text = spath.read_text(encoding="utf-8") if spath.is_file() else None
    figures = _figures(folder)
    name = metrics.get("name", folder.name)
    complete = metrics.get("complete")
    state = "complete" if complete else "stopped early (partial results)"
    sub = [f"t = {_g(metrics.get('t_final', metrics.get('t1')))} s, {state}"]
    if metrics.get("mascot_version"):
        sub.append(f"mascot {metrics['mascot_version']}")
    if "members" in metrics:
        sub.insert(0, f"ensemble of {metrics['members']} members")
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        f"<title>{_e(name)}: mascot report</title><style>{_CSS}</style></head><body>",
        f"<h1>{_e(name)}</h1><p class='sub'>{_e('; '.join(sub))}</p>",
    ]
    description = _description(scenario_text)
    if description:
        parts.append(f"<p>{_e(description)}</p>")
    if metrics.get("message"):
        parts.append(f"<p>{_e(metrics['message'])}</p>")
    parts.append(_claims_section(metrics))
    parts.append(_graph_section(metrics, figures))
    parts.append(_checks_section(scenario_text))
    parts.append(_metrics_section(metrics))
    parts.append(_solver_section(metrics))
    if figures:
        parts.append("<h2 id='figures'>Figures</h2>")
        parts.extend(_figure(stem, uri) for stem, uri in figures.items())
    parts.append(_dataset_section(folder))
    if scenario_text is not None:
        parts.append(f"<h2 id='scenario'>Resolved scenario</h2><pre>{_e(scenario_text)}</pre>")
    parts.append("</body></html>\n")
    return "".join(parts)


def _sweep_report(folder: Path) -> str:
    """The text of `report.html` for the sweep folder `folder` (see `report_html`)."""
    try:
        info = json.loads((folder / "sweep.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise MascotError(f"{folder / 'sweep.json'}: cannot read: {err}") from None
    if not isinstance(info, dict):
        raise MascotError(f"{folder / 'sweep.json'}: is not a table")
    name = info.get("name", folder.name)
    runs, done = info.get("runs", 0), info.get("runs_complete", 0)
    sub = f"sweep of {info.get('points')} points x {info.get('members')} members ({runs} runs)"
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        f"<title>{_e(name)}: mascot sweep report</title><style>{_CSS}</style></head><body>",
        f"<h1>{_e(name)}</h1><p class='sub'>{_e(sub)}; mascot "
        f"{_e(info.get('mascot_version', ''))}</p>",
        "<h2 id='runs'>Runs</h2><table><tr><th>quantity</th><th>value</th><th>outcome</th></tr>",
        f"<tr><td>runs completed</td><td class='num'>{_e(done)} of {_e(runs)}</td>"
        f"<td>{_mark(done == runs)}</td></tr>",
        f"<tr><td>points failed</td><td class='num'>{_e(info.get('points_failed'))}</td>"
        f"<td>{_mark(not info.get('points_failed'))}</td></tr></table>",
    ]
    axes = info.get("axes") or {}
    parts.append("<h2 id='axes'>Axes</h2>")
    parts.append(_table([(str(k), _short(v)) for k, v in axes.items()], ("key", "values")))
    nc = folder / "sweep.nc"
    if nc.is_file() and info.get("kind") != "latin_hypercube":
        import xarray as xr

        from ._sweep._plot import best_points

        with xr.open_dataset(nc) as ds:
            rows = []
            for metric in info.get("metrics", []):
                for b in best_points(ds.load(), metric, 3):
                    where = ", ".join(f"{k} = {_g(v)}" for k, v in b["values"].items())
                    rows.append((metric, f"{where}: {_g(b[metric])} (success "
                                 f"{b['success_rate']:.0%})"))  # fmt: skip
        parts.append("<h2 id='best'>Best points (smallest median over the members)</h2>")
        parts.append(_table(rows, ("metric", "point")))
    if info.get("failed"):
        rows = [(_short(f.get("values", f.get("point"))), _short(f.get("reason", f)))
                for f in info["failed"]]  # fmt: skip
        parts.append("<h2 id='failed'>Failed points</h2>" + _table(rows, ("point", "reason")))
    figures = _figures(folder)
    if figures:
        parts.append("<h2 id='figures'>Figures</h2>")
        parts.extend(_figure(stem, uri) for stem, uri in figures.items())
    parts.append(f"<h2 id='sweep'>sweep.json</h2><pre>{_e(json.dumps(info, indent=2))}</pre>")
    parts.append("</body></html>\n")
    return "".join(parts)


def write_report(folder: str | os.PathLike[str]) -> Path:
    """Write `report.html` into the results folder `folder`, atomically (a temporary file
    beside it, renamed into place).

    **Arguments:**

    - `folder`: the results folder.

    **Returns:** the path of `report.html`.
    """
    folder = Path(folder)
    text = report_html(folder)
    target = folder / REPORT
    written = [folder / f for f in ("metrics.json", "sweep.json") if (folder / f).is_file()]
    like = written[0] if written else None  # the mode of the folder's other files
    try:
        write_file(target, text, mode_like=like)
    except OSError as err:
        raise MascotError(f"{target}: cannot write: {err.strerror or err}") from None
    return target
