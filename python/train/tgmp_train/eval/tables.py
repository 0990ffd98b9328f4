"""The Markdown tables of an evaluation report.

:func:`success_table` has the layout of the paper's success-rate table (rows = methods, columns = Gap,
Beam, Stage, Stair Ascent, Stair Descent, Slope Ascent, Slope Descent; percent with two decimals; the best
rate of each column in bold); the others add the intervals, the failure causes (the paper's, and apart
those it does not have), naturalness, diversity and smoothness.
"""

from __future__ import annotations

from collections.abc import Sequence

from tgmp_train.eval.diversity import DiversityResult
from tgmp_train.eval.metrics import MethodReport
from tgmp_train.eval.success import OTHER_FAILURES, PAPER_FAILURES
from tgmp_train.eval.terrains import column_title


def _fmt_percent(x: float) -> str:
    return f"{100.0 * x:.2f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join([":---"] + [":---:"] * (len(header) - 1)) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def success_table(reports: Sequence[MethodReport], terrains: Sequence[str]) -> str:
    """The paper's success-rate table: rows = methods, columns = terrains, percent with two decimals.

    The best rate of each column is bold (ties all bold), as in the paper.

    Args:
        reports: One report per method, in row order.
        terrains: Terrain kinds in column order.

    Returns:
        Markdown.
    """
    best = {t: max(r.success[t].rate for r in reports if t in r.success) for t in terrains}
    rows = []
    for r in reports:
        cells = []
        for t in terrains:
            if t not in r.success:
                cells.append("n/a")
                continue
            text = _fmt_percent(r.success[t].rate)
            cells.append(f"**{text}**" if len(reports) > 1 and r.success[t].rate == best[t] else text)
        rows.append([r.name, *cells])
    header = ["**Method**", *[f"**{column_title(t)}**" for t in terrains]]
    return _table(header, rows)


def interval_table(reports: Sequence[MethodReport], terrains: Sequence[str]) -> str:
    """Success rates with their Wilson intervals and trial counts.

    Args:
        reports: One report per method.
        terrains: Terrain kinds in column order.

    Returns:
        Markdown.
    """
    rows = []
    for r in reports:
        cells = []
        for t in terrains:
            s = r.success.get(t)
            cells.append(
                "n/a"
                if s is None
                else f"{_fmt_percent(s.rate)} [{_fmt_percent(s.ci_low)}, {_fmt_percent(s.ci_high)}] "
                f"({s.successes}/{s.trials})"
            )
        rows.append([r.name, *cells])
    return _table(["Method", *[column_title(t) for t in terrains]], rows)


def failure_table(reports: Sequence[MethodReport], terrains: Sequence[str]) -> str:
    """Failed trials by cause, summed over the given terrains: the paper's causes, then apart the others.

    The paper's four causes (non-foot contact, joint limit, joint acceleration, time-out) always have a
    column; the environment's fall and any other cause outside the paper are listed in a second table,
    marked as not in the paper.

    Args:
        reports: One report per method.
        terrains: Terrain kinds whose trials are counted.

    Returns:
        Markdown.
    """

    def total(r: MethodReport, cause: str) -> int:
        return sum(r.success[t].failures.get(cause, 0) for t in terrains if t in r.success)

    def counts(causes: Sequence[str]) -> list[list[str]]:
        return [[r.name, *[str(total(r, c)) for c in causes]] for r in reports]

    seen = {c for r in reports for t in terrains if t in r.success for c in r.success[t].failures}
    others = [*OTHER_FAILURES, *sorted(seen - set(PAPER_FAILURES) - set(OTHER_FAILURES))]
    paper = _table(["Method", *PAPER_FAILURES.values()], counts(list(PAPER_FAILURES)))
    apart = _table(["Method", *[OTHER_FAILURES.get(c, c) for c in others]], counts(others))
    return (
        "The paper's failure causes:\n\n"
        + paper
        + "\n\nNot failure causes of the paper (this environment's additional terminations, counted apart; "
        "a trial ends at its first failure, so a fall ends it before any later cause of the paper):\n\n"
        + apart
    )


def mmd_table(reports: Sequence[MethodReport], terrains: Sequence[str]) -> str:
    """MMD per terrain and its mean over terrains, per method (lower is closer to the motion data).

    The mean is the paper's single naturalness figure; one taken over fewer terrains than the columns (no
    motion data or no 10-frame trial on some) says over how many.

    Args:
        reports: One report per method.
        terrains: Terrain kinds in column order.

    Returns:
        Markdown.
    """

    def mean(r: MethodReport) -> str:
        if r.mean_mmd is None:
            return "n/a"
        covered = sum(t in r.mmd for t in terrains)
        return f"{r.mean_mmd:.4f}" + (
            "" if covered == len(terrains) else f" ({covered} of {len(terrains)} terrains)"
        )

    rows = [
        [r.name, *[f"{r.mmd[t].mmd:.4f}" if t in r.mmd else "n/a" for t in terrains], mean(r)]
        for r in reports
    ]
    return _table(["Method", *[column_title(t) for t in terrains], "Mean"], rows)


def diversity_table(reports: Sequence[MethodReport], motion: DiversityResult | None) -> str:
    """Silhouette score by terrain per method (and of the motion data).

    Args:
        reports: One report per method.
        motion: The motion data's own result, if any.

    Returns:
        Markdown.
    """
    rows = [[r.name, "n/a" if r.diversity is None else f"{r.diversity.silhouette:.3f}"] for r in reports]
    if motion is not None:
        rows.append(["Motion data", f"{motion.silhouette:.3f}"])
    return _table(["Method", "Silhouette score"], rows)


def smoothness_table(reports: Sequence[MethodReport]) -> str:
    """Mean and standard deviation of joint torques and accelerations over all terrains.

    Args:
        reports: One report per method.

    Returns:
        Markdown.
    """
    rows = []
    for r in reports:
        s = r.smoothness
        if s is None:
            rows.append([r.name, "n/a", "n/a", "n/a", "n/a"])
            continue
        rows.append(
            [
                r.name,
                f"{s.torque.mean:.1f}",
                f"{s.torque.std:.1f}",
                f"{s.acceleration.mean:.1f}",
                f"{s.acceleration.std:.1f}",
            ]
        )
    return _table(
        ["Method", "Torque mean (N m)", "Torque std (N m)", "Acc. mean (rad/s^2)", "Acc. std (rad/s^2)"], rows
    )
