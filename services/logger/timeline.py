"""Adds the run's spans to its rerun log as a `latency/` timeline: per service and tick, the
time it spent in compute, publish (with its notify), wait and sleep, in µs, on the `tick`
timeline (`/latency/stages/<service>/<kind>`), beside the logger's own `/latency/state_to_*`.

Run by `mpl launch` at the end of a traced run, after every service has written its
`trace/<service>.<pid>.spans` (spans.py has the format). The rows go into a part file that
rerun's own `rerun rrd merge` merges with the recording into a new file, which then replaces
the recording: a failure leaves the recording as it was."""

import argparse
import glob
import os
import subprocess
import sys

import numpy as np
import rerun as rr

from spans import KIND

RECORD = np.dtype(
    [("tick", "<u8"), ("start", "<u8"), ("end", "<u8"), ("seq", "<u8"), ("kind", "u1"), ("topic", "u1"), ("peer", "u1"), ("pad", "V5")]
)
SUMMED = {"compute": ["compute"], "publish": ["publish", "notify"], "wait": ["wait"], "sleep": ["sleep"]}


def per_tick(spans: np.ndarray) -> tuple[np.ndarray, dict]:
    """The ticks a service handled (runs of spans of one tick, receipts left out) and, per
    summed kind, its time in each, µs."""
    s = spans[spans["kind"] != KIND["receive"]]
    if len(s) == 0:
        return np.zeros(0, np.int64), {}
    starts = np.flatnonzero(np.r_[True, s["tick"][1:] != s["tick"][:-1]])
    dur = (s["end"].astype(np.int64) - s["start"].astype(np.int64)).clip(min=0) / 1e3
    out = {}
    for name, kinds in SUMMED.items():
        mask = np.isin(s["kind"], [KIND[k] for k in kinds])
        out[name] = np.add.reduceat(np.where(mask, dur, 0.0), starts)
    return s["tick"][starts].astype(np.int64), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trace-dir", required=True)
    ap.add_argument("--rrd", required=True, help="the run's recording, replaced by the merge")
    ap.add_argument("--recording-id", required=True)
    ap.add_argument("--rerun", required=True, help="rerun's command-line program")
    a = ap.parse_args()
    files = sorted(glob.glob(os.path.join(a.trace_dir, "*.spans")))
    if not files:
        print(f"error: no span files in {a.trace_dir}", file=sys.stderr)
        return 1
    by_service: dict = {}
    for f in files:
        service = os.path.basename(f).rsplit(".", 2)[0]
        data = np.fromfile(f, dtype=np.uint8)
        whole = len(data) // RECORD.itemsize * RECORD.itemsize  # a record cut short is left out
        by_service.setdefault(service, []).append(data[:whole].view(RECORD))
    part = a.rrd + ".latency.part"
    merged = a.rrd + ".merged.tmp"
    rec = rr.RecordingStream("mpl", recording_id=a.recording_id)
    rec.save(part)
    rows = 0
    for service, arrays in sorted(by_service.items()):
        for spans in arrays:
            ticks, sums = per_tick(spans)
            if len(ticks) == 0:
                continue
            index = [rr.TimeColumn("tick", sequence=ticks)]
            for name, values in sums.items():
                if not values.any():
                    continue
                rr.send_columns(
                    f"/latency/stages/{service}/{name}",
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
    print(f"{rows} rows of {len(by_service)} services", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
