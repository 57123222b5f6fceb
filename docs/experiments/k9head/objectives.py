"""k9head's grid held out under other fold objectives: phone_cv's, the mean and the worst of the three training ratios to VQF 9D.

    python benchmarks/k9head_proto.py sweep          # writes /tmp/k9head/scores.json (the 146 points)
    python docs/experiments/k9head/objectives.py [/tmp/k9head/scores.json]

Run from the repository root with PYTHONPATH=$PWD. The ratios are each training set's clean and disturbed tyrex
means and its BROAD mean, each over VQF 9D's on the same recordings (docs/fusion.md, "sixth round").
"""
import json
import sys

import numpy as np

sys.path.insert(0, ".")
from benchmarks import k9head_proto  # noqa: E402

ALG, REF = "k6head", "vqf9d"


def ratios(scores: dict, tyrex_names: list[str], broad_names: list[str]) -> np.ndarray:
    """Rows: clean, disturbed (where the training set has them), BROAD; columns: grid points."""
    out = []
    for area in ("NoDist", "_Dist_"):
        names = [n for n in tyrex_names if area in n]
        if names:
            out.append(np.mean([scores["tyrex"][ALG][n] for n in names], 0)
                       / np.mean([scores["tyrex"][REF][n][0] for n in names]))
    if broad_names:
        out.append(np.mean([scores["broad"][ALG][n] for n in broad_names], 0)
                   / np.mean([scores["broad"][REF][n][0] for n in broad_names]))
    return np.array(out)


def held_out(scores: dict, objective) -> tuple[float, float, float]:
    """Held-out clean and disturbed tyrex means and BROAD mean under `objective` (k9head_proto.cv's folds)."""
    held = k9head_proto.cv(scores, objective)["held_out"]
    ty = {n: v[ALG] for n, v in held["tyrex"].items()}
    return (float(np.mean([v for n, v in ty.items() if "NoDist" in n])),
            float(np.mean([v for n, v in ty.items() if "_Dist_" in n])),
            float(np.mean([v[ALG] for v in held["broad"].values()])))


def main(path: str) -> None:
    scores = json.loads(open(path).read())
    for name, objective in (("phone_cv's", None),
                            ("mean of the ratios", lambda ty, br: ratios(scores, ty, br).mean(0)),
                            ("worst of the ratios", lambda ty, br: ratios(scores, ty, br).max(0))):
        print("%-20s held out: clean %.2f, disturbed %.2f, BROAD %.2f" % ((name,) + held_out(scores, objective)))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/tmp/k9head/scores.json")
