"""Paired vs unpaired one-SE rule for the HMM's (kappa, states) CV choice (issue 19 honesty check).
Simulates datasets, pickles them, prints per-rule choices and held-out loss of each choice."""
import sys, warnings, json, pickle, os
from dataclasses import replace
import numpy as np
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[3] / "tests" / "sim"))
from gazeassist.sim.trial import TrialConfig, run_trial
from gazeassist.study.runner import StudyConfig, study_plan
from gazeassist.intent import gaze_hmm as gh
from test_sim_gaze_taskstate import _truth_gaze_goal_trials

def sim(n_users, n_trials, seed, gen, lam):
    f = f"cvdata_{gen}_{lam}_{seed}_{n_users}x{n_trials}.pkl"
    if os.path.exists(f):
        return pickle.load(open(f, "rb"))
    res = []
    for ui, user, tracker, ti, s, _ in study_plan(StudyConfig(n_users=n_users, n_trials=n_trials, seed=seed)):
        user = replace(user, gaze=replace(user.gaze, goal_informativeness=float(lam)), gaze_generator=gen)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res.append(run_trial(TrialConfig(user=user, tracker=tracker, seed=s)))
    gt = _truth_gaze_goal_trials(res)
    pickle.dump(gt, open(f, "wb"))
    return gt

def per_user_table(trials, candidates=(1, 2, 3, 4)):
    m = gh.HMMGazeGoalModel()
    weights = gh.EVIDENCE_WEIGHT_GRID
    groups = [t.user_id for t in trials]
    folds = gh._group_folds(groups, min(m.cv_folds, len(set(groups))))
    users = sorted(set(groups)); g = np.array(groups)
    out = {}
    for n in candidates:
        pt = np.zeros((len(trials), len(weights)))
        for held in folds:
            keep = np.setdiff1d(np.arange(len(trials)), held)
            m._fit_states([trials[i] for i in keep], n); m.evidence_weight_ = 1.0
            pt[held] = gh._weighted_log_losses(m, [trials[i] for i in held], weights)
        out[n] = np.array([pt[g == u].mean(axis=0) for u in users])
    return out, list(weights)

def choose(tab, weights, paired):
    cands = [(n, j) for n in tab for j in range(len(weights))]
    mean = {c: tab[c[0]][:, c[1]].mean() for c in cands}
    best = min(cands, key=mean.get)
    ok = []
    for c in cands:
        if paired:
            d = tab[c[0]][:, c[1]] - tab[best[0]][:, best[1]]
            se = d.std(ddof=1) / np.sqrt(len(d)) if c != best else 0.0
            if d.mean() <= se: ok.append(c)
        else:
            se = tab[best[0]][:, best[1]].std(ddof=1) / np.sqrt(len(tab[best[0]]))
            if mean[c] <= mean[best] + se: ok.append(c)
    w, n = min((weights[j], n) for n, j in ok)
    return n, w

def heldout(train, test, n, w):
    m = gh.HMMGazeGoalModel(n_states=n, evidence_weight=w).fit(train)
    return float(np.mean(gh._weighted_log_losses(m, test, [w])))

def main(sizes):
    cases = [("taskstate", 1.0), ("taskstate", 0.0), ("glance", 1.0)]
    for gen, lam in cases:
        tr_all = sim(16, 2, 5151, gen, lam)
        te = sim(12, 2, 6262, gen, lam)
        users = sorted({t.user_id for t in tr_all}, key=lambda u: int(u.split("_")[-1]))
        for k in sizes:
            for rep in range(16 // k):
                sub = set(users[rep * k:(rep + 1) * k])
                tr = [t for t in tr_all if t.user_id in sub]
                tab, weights = per_user_table(tr)
                row = {"gen": gen, "lam": lam, "users": k, "rep": rep}
                for paired in (False, True):
                    n, w = choose(tab, weights, paired)
                    row["paired" if paired else "unpaired"] = {"states": n, "kappa": w, "heldout": round(heldout(tr, te, n, w), 4)}
                print(json.dumps(row), flush=True)

def report(train_seeds, n_users):
    for gen, lam in [("taskstate", 1.0), ("glance", 1.0), ("taskstate", 0.0)]:
        te = sim(12, 2, 6262, gen, lam)
        for sd in train_seeds:
            tr = sim(n_users, 2, sd, gen, lam)
            tab, weights = per_user_table(tr)
            row = {"gen": gen, "lam": lam, "users": n_users, "train_seed": sd}
            for paired in (False, True):
                n, w = choose(tab, weights, paired)
                row["paired" if paired else "unpaired"] = {"states": n, "kappa": w, "heldout": round(heldout(tr, te, n, w), 4)}
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    if sys.argv[1] == "report":
        report([int(x) for x in sys.argv[2].split(",")], int(sys.argv[3]))
    else:
        main([int(x) for x in sys.argv[1].split(",")])
