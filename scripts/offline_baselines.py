#!/usr/bin/env python3
"""Offline baselines of the paper (Table II): 5-fold cross-validated accuracy of a decision tree
(entropy splits, C4.5-like) and an RBF SVM (grid search over C and gamma, nested inside each
training fold) on the Table III features of each grasp.

Input: a CSV written by `stork evaluate --offline-baselines` with columns
`stream,class,trial,<165 features>` (stream = normal | differenced).
Output (stdout): JSON {stream: {model: {"mean", "sd", "folds"}}}.
"""
import argparse
import csv
import json
import sys

import numpy as np
from sklearn.model_selection import GridSearchCV, RepeatedStratifiedKFold, StratifiedKFold, cross_val_score
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from sklearn.tree import DecisionTreeClassifier


def load(path):
    streams = {}
    with open(path, newline="") as f:
        rows = csv.reader(f)
        header = next(rows)
        if header[:3] != ["stream", "class", "trial"]:
            sys.exit(f"{path}: the header must start with stream,class,trial, found {header[:3]}")
        for line, row in enumerate(rows, start=2):
            if len(row) != len(header):
                sys.exit(f"{path}:{line}: expected {len(header)} values, found {len(row)}")
            x, y = streams.setdefault(row[0], ([], []))
            x.append([float(v) for v in row[3:]])
            y.append(row[1])
    return {s: (np.array(x), np.array(y)) for s, (x, y) in streams.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cv-repeats", type=int, default=6, help="repeats of the 5-fold split")
    args = ap.parse_args()
    outer = RepeatedStratifiedKFold(n_splits=5, n_repeats=args.cv_repeats, random_state=args.seed)
    grid = {
        "svc__C": [2.0**k for k in range(-3, 12, 2)],
        "svc__gamma": [2.0**k for k in range(-13, 2, 2)],
    }
    models = {
        "decision_tree": DecisionTreeClassifier(criterion="entropy", random_state=args.seed),
        "svm_rbf": GridSearchCV(
            make_pipeline(StandardScaler(), SVC(kernel="rbf")),
            grid,
            cv=StratifiedKFold(n_splits=3, shuffle=True, random_state=args.seed),
        ),
    }
    out = {}
    for stream, (x, y) in load(args.csv).items():
        out[stream] = {}
        for name, model in models.items():
            scores = cross_val_score(model, x, y, cv=outer)
            out[stream][name] = {
                "mean": float(scores.mean()),
                "sd": float(scores.std(ddof=1)),
                "folds": len(scores),
            }
    json.dump(out, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
