"""The label-efficiency curve: test error against the number of labelled training frames, per regime.

R and r_all (R with every frame labelled) are one family, "R"; each transfer regime is its own. For each point
of a transfer regime, `labels_needed` reads off how many labelled frames R needs for the same error
(interpolated in log frames between R's points): "with transfer, N labelled frames do what M do without".
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cream.regime_table import BASELINE, all_labels, is_teacher, label  # noqa: E402
from cream.reporting.rows import Run  # noqa: E402


@dataclass
class Point:
    family: str
    labelled: int
    values: np.ndarray  # per seed

    @property
    def mean(self) -> float:
        return float(self.values.mean())

    @property
    def std(self) -> float | None:
        """The sample std over seeds; None for one seed (one value has no spread)."""
        return float(self.values.std(ddof=1)) if len(self.values) > 1 else None

    def text(self) -> str:
        """`mean ± std (n)` over seeds; one seed's value alone, `(1 seed)`."""
        if self.std is None:
            return f"{self.mean:.3f} (1 seed)"
        return f"{self.mean:.3f} ± {self.std:.3f} ({len(self.values)})"


def labelled_counts(runs: list[Run]) -> set[int]:
    return {r.labelled for r in runs if r.labelled is not None and not is_teacher(r.regime)}


def points(runs: list[Run], key: str = "abs_rel") -> dict[str, list[Point]]:
    """family -> its points in increasing labelled frames (the students' runs that record their frames)."""
    by: dict[tuple[str, int], list[float]] = {}
    for r in runs:
        if r.labelled is None or is_teacher(r.regime):
            continue
        family = BASELINE if all_labels(r.regime) else r.regime  # r_all is R's all-labelled point
        by.setdefault((family, r.labelled), []).append(r.metrics[key])
    out: dict[str, list[Point]] = {}
    for (family, n), values in sorted(by.items(), key=lambda kv: kv[0][1]):
        out.setdefault(family, []).append(Point(family, n, np.array(values)))
    return out


def labels_needed(baseline: list[Point], error: float) -> tuple[float | None, str]:
    """Labelled frames the baseline needs for `error` (lower is better), interpolated in log frames along its
    best error so far (R with up to n labels: the envelope never rises, so a noisy point cannot make fewer
    labels look better); None with "more" when it never gets there, "fewer" when its first point does."""
    xs = [p.labelled for p in baseline]
    ys = np.minimum.accumulate([p.mean for p in baseline]).tolist()
    if not ys:
        return None, "more"
    if ys[0] <= error:
        return float(xs[0]), "fewer"
    for (x0, y0), (x1, y1) in zip(zip(xs, ys, strict=True), zip(xs[1:], ys[1:], strict=True), strict=False):
        if y1 <= error <= y0 and y0 != y1:  # the envelope falls here
            t = (y0 - error) / (y0 - y1)
            return float(np.exp(np.log(x0) + t * (np.log(x1) - np.log(x0)))), "at"
    return None, "more"


def sentences(curves: dict[str, list[Point]], key: str = "abs_rel") -> list[str]:
    """Per transfer regime and labelled count: how many labels R needs for the same test error."""
    base = curves.get(BASELINE, [])
    out = []
    for family, pts in curves.items():
        if family == BASELINE or not base:
            continue
        for p in pts:
            m, how = labels_needed(base, p.mean)
            lead = f"{label(family)} with {p.labelled} labelled frames ({key} {p.mean:.3f})"
            if how == "at":
                out.append(f"{lead} does what R does with about {m:.0f} ({m / p.labelled:.1f}x the labels)")
            elif how == "fewer":
                out.append(f"{lead} is no better than R with {m:.0f}, R's fewest")
            else:
                top = min(base, key=lambda q: q.mean)
                out.append(f"{lead} beats R's best, {top.mean:.3f} with {top.labelled} labelled")
    return out


def curve_png(curves: dict[str, list[Point]], key: str = "abs_rel", teacher: float | None = None) -> bytes:
    """Mean test error against labelled frames (log axis) with a ±1 std band over seeds, per family."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    for family, pts in curves.items():
        x = np.array([p.labelled for p in pts])
        y = np.array([p.mean for p in pts])
        s = np.array([p.std or 0.0 for p in pts])  # no band where a point has one seed
        counts = sorted({len(p.values) for p in pts})
        seeds = "/".join(map(str, counts)) + (" seed" if counts == [1] else " seeds")
        ax.plot(x, y, marker="o", label=f"{label(family)} ({seeds})")
        ax.fill_between(x, y - s, y + s, alpha=0.2)
    if teacher is not None:
        ax.axhline(teacher, color="grey", linestyle="--", label="teacher")
    ax.set_xscale("log")
    ax.set_xlabel("labelled training frames")
    ax.set_ylabel(f"test {key} (lower is better)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="small", framealpha=0.8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def curve_table(curves: dict[str, list[Point]], key: str = "abs_rel") -> str:
    counts = sorted({p.labelled for pts in curves.values() for p in pts})
    head = "| Method | " + " | ".join(f"{n} labelled" for n in counts) + " |\n"
    head += "|" + "---|" * (len(counts) + 1) + "\n"
    for family, pts in curves.items():
        at = {p.labelled: p for p in pts}
        cells = [at[n].text() if n in at else "" for n in counts]
        head += f"| {label(family)} | " + " | ".join(cells) + " |\n"
    return head
