"""Streaming labeler across a session's trials: fresh per trial / warm offset / carried window (causal, scored on trial >= 1)."""
import sys, warnings, json, pickle, os
from dataclasses import replace
import numpy as np
from gazeassist.base.errors import DataWarning
from gazeassist.labeling import make_labeler
from gazeassist.labeling.hmm import HMMFilter, HMMParams
from gazeassist.labeling.fixation_rays import FixationRays
from gazeassist.study.metrics import merge_tool

scenario, seed, n_users, n_trials = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
offsets = [float(x) for x in sys.argv[5].split(",")]
cache = f"labcache_{scenario}_{seed}_{n_users}x{n_trials}_{sys.argv[5]}.pkl"
if os.path.exists(cache):
    data = pickle.load(open(cache, "rb"))
else:
    from gazeassist.events import detect_fixations
    from gazeassist.sim.trial import TrialConfig, run_trial
    from gazeassist.study.conditions import make_policy
    from gazeassist.study.metrics import truth_labels_for_fixations
    from gazeassist.study.runner import StudyConfig, study_plan
    cfg = StudyConfig(n_users=n_users, n_trials=n_trials, scenario=scenario, seed=seed, conditions=("teleoperation",))
    data = []
    for ui, user, tracker, ti, trial_seed, cond in study_plan(cfg):
        for off in offsets:
            res = run_trial(TrialConfig(user=user, tracker=replace(tracker, offset_deg=off), seed=trial_seed, scenario=scenario,
                                        trial_id=f"{user.user_id}_trial{ti}"), policy=make_policy(cond))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DataWarning)
                fix = detect_fixations(res.gaze, res.camera, method="ibmm").fixations
                hmm = make_labeler("hmm")
                feats = hmm.features(fix, res.gaze, res.keypoints, res.camera)
            data.append({"user": ui, "trial": ti, "off": off, "feats": feats, "field_sr": hmm.field_sr,
                         "truth": merge_tool(truth_labels_for_fixations(fix, res.ground_truth))})
        print("simulated user", ui, ti, flush=True)
    pickle.dump(data, open(cache, "wb"))

def run_filter(f, rays, names):
    labs = []
    for t in range(len(rays.mid_s)):
        _, lab, p, _, _ = f.push(rays.mid_s[t], rays.mid_s[t], rays.gaze_ray[t], rays.keypoint_ray[t], linked=bool(rays.link[t]))
        labs.append(lab)
    return np.asarray(labs, dtype=str)

def new_filter(d, start=None, cal=20):
    return HMMFilter(d["feats"].names, field_sr=d["field_sr"], max_gap_s=None, estimate_offset=True, start=start, calibration_fixations=cal)

acc = {}
def add(off, k, lab, truth):
    a = acc.setdefault(off, {}).setdefault(k, [0, 0]); a[0] += int(np.sum(merge_tool(lab) == truth)); a[1] += len(truth)

by = {(d["user"], d["trial"], d["off"]): d for d in data}
for (u, ti, off), d in sorted(by.items()):
    names = d["feats"].names
    rays = d["feats"].rays
    f = new_filter(d); cold = run_filter(f, rays, names)
    if ti == 0:
        add(off, "cold_first_trial", cold, d["truth"]); continue
    add(off, "cold", cold, d["truth"])
    prev = [by[(u, k, off)] for k in range(ti)]
    # carried: one filter over the session's trials so far (chain break between trials), scored on this trial
    f = new_filter(d)
    for p in prev:
        r = p["feats"].rays
        link = r.link.copy(); link[0] = False
        run_filter(f, FixationRays(r.names, r.mid_s, r.gaze_ray, r.keypoint_ray, link), names)
    r = rays; link = r.link.copy(); link[0] = False
    carried = run_filter(f, FixationRays(r.names, r.mid_s, r.gaze_ray, r.keypoint_ray, link), names)
    add(off, "carried", carried, d["truth"])
    # warm offset: fresh filter whose start values carry the previous trial's fitted offset and biases only
    hm = make_labeler("hmm"); hm.field_sr = d["field_sr"]; hm.fit_features(prev[-1]["feats"])
    st = HMMParams.start(len(names), field_sr=d["field_sr"])
    st = replace(st, offset_rotvec_rad=np.atleast_2d(hm.params_.offset_rotvec_rad)[-1:].copy(), keypoint_bias=hm.params_.keypoint_bias)
    add(off, "warm_offset", run_filter(new_filter(d, start=st), rays, names), d["truth"])
    hb = make_labeler("hmm"); hb.field_sr = d["field_sr"]
    add(off, "batch", hb.decode_features(d["feats"])[0], d["truth"])
print(json.dumps({str(o): {k: f"{100 * v[0] / max(v[1], 1):.1f} (n {v[1]})" for k, v in a.items()} for o, a in sorted(acc.items())}, indent=1))
