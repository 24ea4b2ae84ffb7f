"""Adds the run's spans to its rerun log as a `latency/` timeline: per service and tick, the
time it spent in compute, publish (with its notify), wait and sleep, in µs, on the `tick`
timeline (`/latency/stages/<service>/<kind>`), beside the logger's own `/latency/state_to_*`.

Run by `mpl launch` at the end of a traced run, with the per-tick times the launcher summed
from every service's spans (crates/launcher/src/trace/stages.rs has the rule). The rows go
into a part file that rerun's own `rerun rrd merge` merges with the recording into a new
file, which then replaces the recording: a failure leaves the recording as it was."""

import argparse
import json
import os
import subprocess
import sys

import numpy as np
import rerun as rr


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--stages", required=True, help='JSON: {service: {"tick": [...], kind: [µs, ...]}}')
    ap.add_argument("--rrd", required=True, help="the run's recording, replaced by the merge")
    ap.add_argument("--recording-id", required=True)
    ap.add_argument("--rerun", required=True, help="rerun's command-line program")
    a = ap.parse_args()
    with open(a.stages) as f:
        stages = json.load(f)
    part = a.rrd + ".latency.part"
    merged = a.rrd + ".merged.tmp"
    rec = rr.RecordingStream("mpl", recording_id=a.recording_id)
    rec.save(part)
    rows = 0
    for service, columns in sorted(stages.items()):
        ticks = np.asarray(columns.pop("tick"), dtype=np.int64)
        if len(ticks) == 0:
            continue
        index = [rr.TimeColumn("tick", sequence=ticks)]
        for kind, values in columns.items():
            values = np.asarray(values, dtype=np.float64)
            if not values.any():
                continue
            rr.send_columns(
                f"/latency/stages/{service}/{kind}",
                indexes=index,
                columns=rr.Scalars.columns(scalars=values),
                recording=rec,
            )
        rows += len(ticks)
    rec.flush()
    del rec
    try:
        done = subprocess.run([a.rerun, "rrd", "merge", a.rrd, part, "-o", merged], capture_output=True, text=True)
        if done.returncode != 0:
            print(f"error: rerun rrd merge failed: {done.stderr.strip()[-500:]}", file=sys.stderr)
            return 1
        os.replace(merged, a.rrd)
    finally:
        for p in (part, merged):
            if os.path.exists(p):
                os.remove(p)
    print(f"{rows} rows of {len(stages)} services", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
