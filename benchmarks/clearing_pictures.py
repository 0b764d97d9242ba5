"""Re-run one stored clearing run (a trial of a clearing grid such as
``paper_table3``, or a round of a clutter-removal grid such as ``vgn_pile``)
with pictures of its attempts: for each attempt (or with ``--failures`` each
failed one), ``NN_TARGET_OUTCOME/camera.png`` (the camera's view at the
observation) and ``grasp.png`` (that view with the
target points, the grasp's fingertips, closing line and approach drawn:
``egrasp demo``'s pictures), and ``attempts.json``; it says whether each
attempt ended as stored (the run is deterministic: same seeds, same code).

    python benchmarks/clearing_pictures.py table3.sqlite adaptive/front/table/5mm/0 --out out/t3
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("db")
    p.add_argument("trial", help="METHOD/EXPERIMENT/BIN/NOISE/INDEX (egrasp report DB --trials)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--failures", action="store_true", help="pictures of the failed attempts only")
    a = p.parse_args(argv)

    from egrasp_drake.apps.bench.replay import stored_trial
    from egrasp_drake.apps.bench.runner import limit_threads, run_clearing_trial, run_vgn_trial
    from egrasp_drake.apps.demo import write_images

    limit_threads()
    trial, settings, row = stored_trial(a.db, a.trial)
    if not settings.clearing and not settings.vgn:
        print(f"{a.trial} is not a clearing run; use egrasp demo --replay", file=sys.stderr)
        return 2
    stored = json.loads(row["result_json"] or "{}").get("attempts", [])
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = []

    def on_attempt(att, result):
        was = stored[att.number - 1]["outcome"] if att.number <= len(stored) else "-"
        lines.append(
            f"{att.number:2d} {att.target:<12} try {att.attempt}  {att.outcome:<18} "
            f"(stored: {was})  {att.reason[:80]}"
        )
        print(lines[-1], flush=True)
        if a.failures and att.outcome == "success":
            return
        d = out / f"{att.number:02d}_{att.target}_{att.outcome}"
        d.mkdir(exist_ok=True)
        write_images(d, result)

    run = run_vgn_trial if settings.vgn else run_clearing_trial
    r = run(trial, settings, reuse=False, on_attempt=on_attempt)
    (out / "attempts.json").write_text(
        json.dumps([dataclasses.asdict(x) for x in r.attempts], indent=1)
    )
    print(
        f"cleared {r.successes}/{len(getattr(r, 'targets', None) or r.placed)} in "
        f"{len(r.attempts)} attempts "
        f"(stored: {row['reason']}); {r.t_cpu:.0f} s CPU; pictures in {out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
