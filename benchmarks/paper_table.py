"""The README's experiment tables, from bench result directories, beside the paper's.

    python benchmarks/paper_table.py results/paper1216 results/paper20

Reads each directory's ``summary.json`` and ``paired.json`` (written by
``dual-retrieval bench``) and prints the measures of the paper's Tables I-II per N and
policy (means over solved episodes where the bench marks them so), then Search's
paired makespan reduction against every other policy.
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
}
ROWS = (
    ("turn-taking rate (%)", "turn_taking_rate", 100.0, "solved"),
    ("#objects relocated", "relocated", 1.0, "solved"),
    ("success rate (%)", "success", 100.0, "all"),
    ("#replanning", "replans", 1.0, "all"),
    ("TAMP time per task (s)", "tamp_time_per_task", 1.0, "all"),
    ("makespan (s)", "makespan", 1.0, "solved"),
)


def load(dirs: list[Path]) -> tuple[list[dict], list[dict]]:
    summary, paired = [], []
    for d in dirs:
        summary += json.loads((d / "summary.json").read_text())
        paired += json.loads((d / "paired.json").read_text())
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
    for label, key, scale, which in ROWS:
        for k, n in enumerate(ns):
            vals = []
            for p in policies:
                s = cell.get((p, n))
                v = None if s is None else s.get(f"{key}_solved_mean" if which == "solved" else f"{key}_mean")
                vals.append("-" if v is None else f"{scale * v:.3g}" if scale * v < 100 else f"{scale * v:.1f}")
            name = f"{label}{', over solved' if which == 'solved' else ''}" if k == 0 else ""
            print(f"| {name} | {n} | " + " | ".join(vals) + f" | {PAPER.get(key, {}).get(n, '')} |")
    print("\nSearch's makespan reduction against each policy (paired, instances both solved):\n")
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
            )
        print(f"| {n} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
