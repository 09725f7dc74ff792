"""bench.py's report as Markdown: Table V on this machine, and the peers' fps ratios in the same run."""

from __future__ import annotations

from typing import Any


def _roofline_line(roofline: dict[str, dict]) -> str:
    parts = []
    for k, v in roofline.items():
        if v.get("emulated"):
            parts.append(f"{k} emulated, not measured")
        else:
            parts.append(f"{k} {'-' if v['gflops'] is None else round(v['gflops'])} ({v['how']})")
    return "; ".join(parts)


def to_markdown(report: dict[str, Any]) -> str:
    m, acc = report["machine"], report.get("accuracy") or {"backends": {}}
    nets = report.get("networks") or []
    many = len(nets) > 1
    what = "networks " + "; ".join(n["label"] for n in nets) if many else f"student {report['student']}"
    isa = " ".join(m["isa"]) or "no ISA flags read"
    bf16, gpu = "yes" if m.get("native_bf16") else "no", m["gpu"] or "none"
    lines = [
        f"# Table V on {m['cpu']} ({m['cores']} cores, {isa}; native bf16: {bf16}; GPU: {gpu})",
        "",
        f"{what}; batch 1; {report['runs']} timed runs after {report['warmup']} warm-up",
        f"roofline GFLOP/s (int8: GOP/s), all cores, per precision: {_roofline_line(report['roofline'])}",
    ]
    for graph in ("cpu", "avx2"):
        names = sorted({r["backend"] for r in report["rows"] if r.get("graph") == graph})
        if names:
            what = "the network's CPU rewrite" + (", deconvs as phase convs" if graph == "avx2" else "")
            lines.append(f"{', '.join(names)}: {what} (cream.export.cpu_graph, same function)")
    if acc.get("images"):
        lines.append(
            f"accuracy: {acc['images']} {acc['split']} images at {acc['resolution']}, change vs torch_fp32"
        )
    lines += [
        "",
        "| resolution | backend | fps mean (min, max) | ms mean | GFLOP/s | % roofline (own precision) "
        "| Mpx/s "
        "| delta1 change (pp) | rmse change (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        own = (nets[r["network_index"]].get("accuracy") if many else acc) or {"backends": {}}
        a = own["backends"].get(r["backend"], {})
        d1 = f"{a['delta1_change_pp']:+.2f}" if "delta1_change_pp" in a else "-"
        dr = f"{a['rmse_change_m']:+.4f}" if "rmse_change_m" in a else "-"
        if "fps" not in r:
            label = f"{r['network']}: {r['backend']}" if many else r["backend"]
            lines.append(f"| {r['resolution']} | {label} | {r['note']} | | | | | | |")
            continue
        f, frac = r["fps"], r["roofline_fraction"]
        name = f"{r['backend']} ({r['note']})" if r["note"] else r["backend"]
        name = f"{r['network']}: {name}" if many else name
        lines.append(
            f"| {r['resolution']} | {name} | {f['mean']:.1f} ({f['min']:.1f}, {f['max']:.1f}) "
            f"| {f['mean_ms']:.2f} | {r['gflops']:.0f} | {'-' if frac is None else f'{100 * frac:.1f}'} "
            f"| {r['mpix_per_s']:.1f} | {d1} | {dr} |"
        )
    if many:
        lines += peers_markdown(report)
    return "\n".join(lines) + "\n"


def peer_table(rows: list[dict[str, Any]], networks: list[dict[str, Any]]) -> dict[str, Any]:
    """Per resolution and backend, each network's fps and its ratio to the reference (Table I's student, the
    first `student` entry, else the first network) on the same backend in the same run."""
    names = [n["name"] for n in networks]
    ref = names.index("student") if "student" in names else 0
    table: dict[str, Any] = {"reference": networks[ref]["label"], "cells": []}
    keys = list(dict.fromkeys((r["resolution"], r["backend"]) for r in rows))
    by = {(r["resolution"], r["backend"], r["network_index"]): r for r in rows}
    for res, be in keys:
        fps = [by.get((res, be, i), {}).get("fps", {}).get("mean") for i in range(len(networks))]
        base = fps[ref]
        ratio = [f / base if f and base else None for f in fps]
        table["cells"].append({"resolution": res, "backend": be, "fps": fps, "ratio": ratio})
    return table


def peers_markdown(report: dict[str, Any]) -> list[str]:
    nets, table = report["networks"], report["peers"]
    lines = ["", f"## Peers in the same run: fps at batch 1 (ratio to {table['reference']})", ""]
    for n in nets:
        weights = "trained" if n["trained"] else "random weights (speed only)"
        macs = ", ".join(f"{k} {v / 1e9:.2f}" for k, v in n["gmacs"].items())
        lines.append(f"- {n['label']}: {n['params'] / 1e6:.2f} M parameters, GMACs {macs}; {weights}")
    lines += ["", "| resolution | backend | " + " | ".join(n["name"] for n in nets) + " |"]
    lines.append("|---|---|" + "---|" * len(nets))
    for c in table["cells"]:
        cells = [
            "-" if f is None else f"{f:.1f} ({'-' if r is None else f'{r:.2f}x'})"
            for f, r in zip(c["fps"], c["ratio"], strict=True)
        ]
        lines.append(f"| {c['resolution']} | {c['backend']} | " + " | ".join(cells) + " |")
    return lines
