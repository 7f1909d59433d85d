"""Progress of the robust clone's second PPO phase (ppo-more.yaml) from its metrics (while it runs, or once it is done).

Usage: .venv/bin/python experiments/robust-clone/more/progress.py [runs/robust-clone/ppo-more/stage2/metrics.csv]
Prints agent steps, and the mean training SR and hidden SR of the first and the last 20 updates.
"""
import csv
import sys

rows = list(csv.DictReader(open(sys.argv[1] if len(sys.argv) > 1 else "runs/robust-clone/ppo-more/stage2/metrics.csv")))


def mean(part, key):
    v = [float(r[key]) for r in part if r[key] not in ("", "nan")]
    return sum(v) / len(v) if v else float("nan")


first, last = rows[:20], rows[-20:]
print(f"{int(rows[-1]['steps']):,} agent steps, {len(rows)} updates")
print(f"training SR: first 20 updates {100 * mean(first, 'success'):.1f} %, last 20 {100 * mean(last, 'success'):.1f} %")
print(f"hidden SR: first 20 updates {100 * mean(first, 'hidden_sr'):.1f} %, last 20 {100 * mean(last, 'hidden_sr'):.1f} %")
