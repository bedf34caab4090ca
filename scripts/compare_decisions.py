#!/usr/bin/env python3
"""Compares two runs decision by decision.

Usage: compare_decisions.py A B

A and B are either JSON-lines files of `stork evaluate --decisions` or JSON arrays of
`stork replay --json`, of the same grasps in the same order. Prints the number of grasps, how
many decisions differ (label, pass, novelty flag, early decision) and the largest difference of
a confidence and of a posterior entry; exits 1 if any decision differs.
"""
import json
import sys


def load(path):
    with open(path) as f:
        text = f.read()
    if text.lstrip().startswith("["):
        return json.loads(text)
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def early(g):
    if "early" in g:
        return tuple(g["early"]) if g["early"] is not None else None
    return (g.get("early_label"), g.get("early_steps"))


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    a, b = load(sys.argv[1]), load(sys.argv[2])
    if len(a) != len(b):
        sys.exit(f"{sys.argv[1]} has {len(a)} grasps, {sys.argv[2]} {len(b)}")
    differ = {"label": 0, "passed": 0, "novel": 0, "early": 0}
    conf = post = 0.0
    for x, y in zip(a, b):
        truth = x.get("class", x.get("truth"))
        if truth != y.get("class", y.get("truth")):
            sys.exit("the runs present different grasps")
        for key in ("label", "passed", "novel"):
            differ[key] += x[key] != y[key]
        differ["early"] += early(x) != early(y)
        conf = max(conf, abs(x["confidence"] - y["confidence"]))
        if "posterior" in x:
            post = max(post, max((abs(p - q) for p, q in zip(x["posterior"], y["posterior"])), default=0.0))
    changed = sum(differ.values())
    print(
        f"{len(a)} grasps; decisions differing: label {differ['label']}, pass {differ['passed']}, "
        f"novel {differ['novel']}, early {differ['early']}; largest confidence difference "
        f"{conf:.3g}" + (f", largest posterior difference {post:.3g}" if "posterior" in a[0] else "")
    )
    sys.exit(1 if changed else 0)


if __name__ == "__main__":
    main()
