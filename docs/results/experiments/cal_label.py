"""Streaming labeler: calibration_fixations (first EM fit) swept; causal accuracy (tool-merged) per offset."""
import sys, json, pickle
import numpy as np
from gazeassist.labeling.hmm import HMMFilter
from gazeassist.study.metrics import merge_tool

cache = sys.argv[1]
data = pickle.load(open(cache, "rb"))
cals = [int(x) for x in sys.argv[2].split(",")]
acc = {}
for d in data:
    rays = d["feats"].rays
    for c in cals:
        f = HMMFilter(d["feats"].names, field_sr=d["field_sr"], max_gap_s=None, estimate_offset=True, calibration_fixations=c)
        labs = []
        for t in range(len(rays.mid_s)):
            _, lab, p, _, _ = f.push(rays.mid_s[t], rays.mid_s[t], rays.gaze_ray[t], rays.keypoint_ray[t], linked=bool(rays.link[t]))
            labs.append(lab)
        a = acc.setdefault(d["off"], {}).setdefault(c, [0, 0])
        a[0] += int(np.sum(merge_tool(np.asarray(labs, dtype=str)) == d["truth"])); a[1] += len(d["truth"])
print(json.dumps({str(o): {str(c): round(100 * v[0] / v[1], 1) for c, v in a.items()} for o, a in sorted(acc.items())}))
