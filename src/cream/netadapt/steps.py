"""The steps of one prune.py search: the Pareto points of the starting network, each step's chosen
proposal and the last network, timed on the backend or predicted by the latency table."""

from __future__ import annotations

import logging
from typing import Any

from cream.export.onnx_export import resolution_label
from cream.models.pruning import Prunable, prune_block
from cream.netadapt.block_timing import block_shapes
from cream.netadapt.pareto_outputs import pareto_point, write_outputs
from cream.netadapt.search import Search, load_table, proposals

log = logging.getLogger(__name__)


class Steps:
    """One search from `net`: its latency table and the points it has passed."""

    def __init__(self, search: Search, net: Prunable) -> None:
        self.search, self.settings = search, search.settings
        self.local = self.settings.local
        self.measured = search.measure(net) if self.local else None
        self.shapes = block_shapes(net, search.h, search.w)
        self.table = load_table(search, net, self.shapes)
        self.start = list(
            net.widths
        )  # predictions add the table's differences to the starting network's time
        self.points: list[dict] = []

    def ms_of(self, widths: list[int]) -> float:
        """The last timing of the network (measured), or the table's prediction for these widths."""
        m = self.measured
        return m["mean_ms"] if m is not None else self.table.predict(self.shapes, self.start, widths)

    def point(self, step: int, net: Prunable, extra: dict) -> dict:
        predicted = self.table.predict(self.shapes, self.start, net.widths)
        return pareto_point(step, net, self.measured, predicted, self.search.scores(net), extra)

    def retime(self, net: Prunable) -> None:
        self.measured = self.search.measure(net) if self.local else None

    def first(self, net: Prunable, *, model_arg: str, checkpoint: str) -> dict[str, Any]:
        """The report of the starting network: its point scored on val and test."""
        s, table = self.settings, self.table
        first = self.point(0, net, {})
        first["test"] = self.search.scores(net, split="test")
        self.points.append(first)
        source = s.backend if self.local else f"latency table {s.latency_table} ({table.backend})"
        return {
            "checkpoint": checkpoint,
            "resolution": resolution_label(self.search.h, self.search.w),
            "latency_source": source,
            "target": {"ms": s.goal_ms, "fps": 1000.0 / s.goal_ms},
            "config": dict(s.config),
            "precision": self.search.precision,
            "model_arg": model_arg,
            "table": {"noise_ms": table.noise_ms, "raw": table.raw, "used": table.blocks}
            if self.local
            else None,
            "points": self.points,
        }

    def walk(self, net: Prunable, report: dict[str, Any]) -> tuple[Prunable, str]:
        """Steps until the target or prune.max_steps: the network reached and why the walk stopped."""
        p, search = self.settings.search, self.search
        step_ms = p.step_fraction * self.ms_of(net.widths)
        for step in range(1, p.max_steps + 1):
            options = proposals(net, self.shapes, self.table, step_ms, p.granularity)
            if not options:
                at_min = all(w <= p.granularity for w in net.widths)
                return net, "stopped: " + (
                    "every block is at its minimum width" if at_min
                    else "the latency table shows no saving for any block that can still be pruned"
                )  # fmt: skip
            base = search.scores(net, search.quick_val)["abs_rel"]
            for o in options:
                trial, _ = prune_block(net, o["block"], o["from"] - o["to"])
                o["abs_rel"] = search.scores(search.finetune(trial, p.proposal_steps), search.quick_val)[
                    "abs_rel"
                ]
                o["loss_per_ms"] = (o["abs_rel"] - base) / max(o["saved_ms"], 1e-6)
            choice = min(options, key=lambda o: o["loss_per_ms"])
            net, _ = prune_block(net, choice["block"], choice["from"] - choice["to"])
            net = search.finetune(net, p.finetune_steps)
            self.retime(net)
            point = self.point(step, net, {"choice": choice, "proposals": options})
            self.points.append(point)
            # written after each step: a stop keeps them
            write_outputs(search.out, report | {"status": f"running: step {step}", "final": point})
            log.info(
                "step %d: block %d %d -> %d, %.1f fps, val delta1 %.4f",
                step,
                choice["block"],
                choice["from"],
                choice["to"],
                point["fps"],
                point["val"]["delta1"],
            )
            if self.ms_of(net.widths) <= self.settings.goal_ms:
                return net, "target met"
        return net, f"stopped after prune.max_steps={p.max_steps} steps"

    def last(self, net: Prunable) -> tuple[Prunable, dict[str, Any], bool]:
        """prune.final_steps more fine-tuning: the last network, its point (val and test), and whether it
        meets the target."""
        final_steps = self.settings.search.final_steps
        net = self.search.finetune(net, final_steps)
        self.retime(net)
        final = self.point(len(self.points), net, {"final_steps": final_steps})
        final["test"] = self.search.scores(net, split="test")
        return net, final, self.ms_of(net.widths) <= self.settings.goal_ms
