"""A user's own node in Python that replaces the learner: it publishes one known preference Ĥ
for every state, as a supervisor who says what they want up front (no learning). Flocking, the
oracle and the planner read it as they read the learner's Ĥ; in lockstep it answers every
state with the Ĥ of that tick, so they can wait for it.

    [services.known]
    command = ["{python}", "examples/python/known_preference.py", "--h", "0.5", "0.8", "0.4", "0.5"]
    inputs = ["state"]
    outputs = ["preference"]
    depends_on = ["physics"]

`--h` is the normalised preference (inner distance, height, speed, safety distance; each 0..1
over the ranges below)."""

import argparse
import sys

import mpl_schema as schema
import transport

# The physical range of each behaviour (spec/mpl.md: inner distance 2..5 m, height 0..30 m,
# speed 3..8 m/s, safety distance 0..3 m).
RANGES = [(2.0, 5.0), (0.0, 30.0), (3.0, 8.0), (0.0, 3.0)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--h", type=float, nargs=4, default=[0.5, 0.33, 0.4, 0.5])
    a = ap.parse_args()
    if not all(0.0 <= v <= 1.0 for v in a.h):
        print(f"error: --h {a.h}: every value must lie in 0..1", file=sys.stderr)
        return 2

    def preference(_state):
        p = schema.Preference()
        for i, (v, (lo, hi)) in enumerate(zip(a.h, RANGES)):
            p.h[i] = v
            p.h_physical[i] = lo + v * (hi - lo)
        return p

    transport.answer_every_state("preference", preference)
    return 0


if __name__ == "__main__":
    sys.exit(main())
