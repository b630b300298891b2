"""The README's experiment tables, from bench result directories, beside the paper's.

    python benchmarks/paper_table.py results/paper1216 results/paper20

Reads each directory's ``summary.json`` and ``paired.json`` (written by
``dual-retrieval bench``) and prints the measures of the paper's Tables I-II per N and
policy (means over solved episodes where the bench marks them so), then Search's
paired makespan reduction against every other policy. A physics bench
(``--motion physics``) adds the simulated execution time, drops, displaced and
toppled objects, and Search's paired execution-time reduction beside the paper's
Table II (``paired_execution_time.json``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

#: The paper's Table I (N = 12, 16, 20) and Table II (N = 20 makespan): search / greedy / distance / random.
PAPER = {
    "turn_taking_rate": {
        12: "82.2 / 76.7 / 6.67 / 41.1",
        16: "52.9 / 53.3 / 15.2 / 39.5",
        20: "50.4 / 42.8 / 14.7 / 33.1",
    },
    "relocated": {12: "2.40 / 2.47 / 2.33 / 2.73", 16: "3.30 / 3.87 / 3.63 / 3.73", 20: "4.00 / 4.63 / 4.40 / 4.47"},
    "success": {12: "100 / 100 / 100 / 100", 16: "100 / 93.3 / 96.7 / 93.3", 20: "93.3 / 93.3 / 96.7 / 96.7"},
    "replans": {12: "0.33 / 0.27 / 0.10 / 0.73", 16: "0.30 / 0.93 / 0.57 / 0.73", 20: "0.07 / 0.93 / 0.63 / 0.80"},
    "tamp_time_per_task": {
        12: "13.4 / 9.26 / 8.39 / 9.59",
        16: "16.9 / 12.2 / 10.8 / 11.3",
        20: "21.0 / 15.9 / 14.7 / 15.1",
    },
    "makespan": {20: "72.4 / 90.6 / 99.6 / 93.9 (Table II)"},
    "execution_time": {20: "72.4 / 90.6 / 99.6 / 93.9 (Table II, dynamic simulation)"},
}
#: Search's execution-time reduction in the paper's Table II (1 - 72.4 / other).
PAPER_REDUCTION = {"greedy": 20.1, "distance": 27.3, "random": 22.9}
ROWS = (
    ("turn-taking rate (%)", "turn_taking_rate", 100.0, "solved"),
    ("#objects relocated", "relocated", 1.0, "solved"),
    ("success rate (%)", "success", 100.0, "all"),
    ("#replanning", "replans", 1.0, "all"),
    ("TAMP time per task (s)", "tamp_time_per_task", 1.0, "all"),
    ("makespan (s)", "makespan", 1.0, "solved"),
)
#: Rows of a physics bench (``--motion physics``), when its summary has them.
PHYSICS_ROWS = (
    ("execution time (s, simulated)", "execution_time", 1.0, "solved"),
    ("#drops", "drops", 1.0, "all"),
    ("#displaced objects", "displaced", 1.0, "all"),
    ("#toppled objects", "toppled", 1.0, "all"),
)


def load(dirs: list[Path], paired_name: str = "paired.json") -> tuple[list[dict], list[dict]]:
    summary, paired = [], []
    for d in dirs:
        summary += json.loads((d / "summary.json").read_text())
        if (d / paired_name).exists():
            paired += json.loads((d / paired_name).read_text())
    return summary, paired


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", type=Path)
    args = ap.parse_args(argv)
    summary, paired = load(args.dirs)
    policies = list(dict.fromkeys(s["policy"] for s in summary))
    ns = sorted({s["n_objects"] for s in summary})
    cell = {(s["policy"], s["n_objects"]): s for s in summary}
    print("| measure | N | " + " | ".join(policies) + " | paper: search / greedy / distance / random |")
    print("|---|---|" + "---|" * len(policies) + "---|")
    physics = PHYSICS_ROWS if all("execution_time_mean" in s for s in summary) else ()
    for label, key, scale, which in ROWS + physics:
        for k, n in enumerate(ns):
            vals = []
            for p in policies:
                s = cell.get((p, n))
                v = None if s is None else s.get(f"{key}_solved_mean" if which == "solved" else f"{key}_mean")
                vals.append("-" if v is None else f"{scale * v:.3g}" if scale * v < 100 else f"{scale * v:.1f}")
            name = f"{label}{', over solved' if which == 'solved' else ''}" if k == 0 else ""
            print(f"| {name} | {n} | " + " | ".join(vals) + f" | {PAPER.get(key, {}).get(n, '')} |")
    _reductions("makespan", paired, policies, ns)
    if physics:
        _, executed = load(args.dirs, "paired_execution_time.json")
        _reductions("execution time (simulated)", executed, policies, ns, paper=True)


def _reductions(what: str, paired: list[dict], policies: list[str], ns: list[int], paper: bool = False) -> None:
    """Search's paired reduction of ``what`` against each other policy, per N."""
    print(f"\nSearch's {what} reduction against each policy (paired, instances both solved):\n")
    others = [p for p in policies if p != "search"]
    print("| N | " + " | ".join(f"vs {o}" for o in others) + " |")
    print("|---|" + "---|" * len(others))
    for n in ns:
        row = []
        for o in others:
            r = next(
                (x for x in paired if x["n_objects"] == n and x["other"] == o and x["reference"] == "search"), None
            )
            row.append(
                "-"
                if r is None
                else f"{r['reduction_pct']:.1f} % [{r['ci_low_pct']:.1f}, {r['ci_high_pct']:.1f}], "
                f"{r['wins']}/{r['ties']}/{r['losses']}, p = {r['sign_p']:.2g}"
                + (f" (paper {PAPER_REDUCTION[o]} %)" if paper and n == 20 and o in PAPER_REDUCTION else "")
            )
        print(f"| {n} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
