#!/usr/bin/env python3
"""The EGO suite beside Optuna (GPSampler, TPESampler), egobox (q = 4 Kriging believer and
q = 1) and random search, in one table.

Every method runs the same functions (taken from `egodrive-hpo bench suite --list`, which also
gives reference values this script checks its own implementations against), the same seeds and
the same budget in evaluations (default 20 initial + 40 more). Each run is scored by the
noiseless value at its best observation (the observation itself for noiseless functions), so a
lucky noise draw does not count. egodrive's column is `egodrive-hpo bench suite --json`, run by
this script or read from a file given with --egodrive-json.

Run it through bench/ego_suite.sh, which makes the virtual environment (target/bench-venv) and
installs the Python packages from PyPI; it is not part of setup or CI (about an hour on two
cores). Per-method results are cached in --cache-dir, so an interrupted run resumes and a
second run only prints.

Notes on fairness, stated in the table's header too:
- Optuna's samplers are sequential (q = 1): it gets one GP/TPE update per evaluation, the most
  favourable setting for it; egodrive and egobox-kb4 update once per batch of q.
- Initial designs: egodrive maximin LHS, egobox its own LHS, Optuna its random startup trials
  (n_startup_trials = init); all of the same size.
- The noise draws differ between methods (each uses its own generator), the noise level is the
  same.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
METHODS = ["egodrive", "optuna-gp", "optuna-tpe", "egobox-kb4", "egobox-q1", "random"]
TITLES = {
    "egodrive": "egodrive (q=4)",
    "optuna-gp": "Optuna GP (q=1)",
    "optuna-tpe": "Optuna TPE (q=1)",
    "egobox-kb4": "egobox KB (q=4)",
    "egobox-q1": "egobox (q=1)",
    "random": "random",
}


# --- the test functions, as in hpo-host/study/src/synthetic.rs ---------------------------

HART_ALPHA = np.array([1.0, 1.2, 3.0, 3.2])
HART6_A = np.array(
    [
        [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
        [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
        [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
        [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
    ]
)
HART6_P = np.array(
    [
        [0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886],
        [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
        [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650],
        [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381],
    ]
)
HART3_A = np.array([[3.0, 10.0, 30.0], [0.1, 10.0, 35.0], [3.0, 10.0, 30.0], [0.1, 10.0, 35.0]])
HART3_P = np.array(
    [[0.3689, 0.1170, 0.2673], [0.4699, 0.4387, 0.7470], [0.1091, 0.8732, 0.5547], [0.03815, 0.5743, 0.8828]]
)


def branin(x):
    a, b = x
    t = b - 5.1 / (4 * math.pi**2) * a * a + 5 / math.pi * a - 6
    return t * t + 10 * (1 - 1 / (8 * math.pi)) * math.cos(a) + 10


def sixhump(x):
    a, b = x
    return (4 - 2.1 * a * a + a**4 / 3) * a * a + a * b + (-4 + 4 * b * b) * b * b


def hartmann(a_mat, p_mat):
    def f(x):
        x = np.asarray(x)
        return float(-np.sum(HART_ALPHA * np.exp(-np.sum(a_mat * (x - p_mat) ** 2, axis=1))))

    return f


def ackley(x):
    x = np.asarray(x)
    d = len(x)
    return float(
        -20 * math.exp(-0.2 * math.sqrt(np.sum(x * x) / d)) - math.exp(np.sum(np.cos(2 * math.pi * x)) / d) + 20 + math.e
    )


def rosenbrock(x):
    x = np.asarray(x)
    return float(np.sum(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2))


def levy(x):
    w = 1 + (np.asarray(x) - 1) / 4
    mid = np.sum((w[:-1] - 1) ** 2 * (1 + 10 * np.sin(math.pi * w[:-1] + 1) ** 2))
    return float(np.sin(math.pi * w[0]) ** 2 + mid + (w[-1] - 1) ** 2 * (1 + np.sin(2 * math.pi * w[-1]) ** 2))


def styblinski(x):
    x = np.asarray(x)
    return float(0.5 * np.sum(x**4 - 16 * x * x + 5 * x))


def michalewicz(x):
    x = np.asarray(x)
    i = np.arange(1, len(x) + 1)
    return float(-np.sum(np.sin(x) * np.sin(i * x * x / math.pi) ** 20))


def holdertable(x):
    a, b = x
    r = math.sqrt(a * a + b * b)
    return -abs(math.sin(a) * math.cos(b) * math.exp(abs(1 - r / math.pi)))


def rastrigin(x):
    x = np.asarray(x)
    return float(10 * len(x) + np.sum(x * x - 10 * np.cos(2 * math.pi * x)))


FUNCTIONS = {
    "branin": branin,
    "sixhump": sixhump,
    "hartmann3": hartmann(HART3_A, HART3_P),
    "hartmann6": hartmann(HART6_A, HART6_P),
    "ackley5": ackley,
    "rosenbrock4": rosenbrock,
    "levy6": levy,
    "styblinski4": styblinski,
    "michalewicz5": michalewicz,
    "holdertable": holdertable,
    "rastrigin4": rastrigin,
}


class Recorder:
    """Evaluates a suite function with its noise and records every evaluation."""

    def __init__(self, spec, seed, budget):
        self.f = FUNCTIONS[spec["function"]]
        self.low = np.array(spec["low"])
        self.high = np.array(spec["high"])
        self.noise_sd = spec["noise_sd"]
        self.rng = np.random.default_rng(seed * 1_000_003 + 17)
        self.budget = budget
        self.noisy: list[float] = []
        self.clean: list[float] = []

    def __call__(self, x) -> float:
        x = np.clip(np.asarray(x, dtype=float), self.low, self.high)
        clean = self.f(x)
        noisy = clean + (self.noise_sd * self.rng.standard_normal() if self.noise_sd > 0 else 0.0)
        self.noisy.append(noisy)
        self.clean.append(clean)
        return noisy

    def best_clean(self) -> float:
        # Only the first `budget` evaluations count (egobox may evaluate its DOE once more).
        noisy = self.noisy[: self.budget]
        i = int(np.argmin(noisy))
        return self.clean[i]


# --- the methods ---------------------------------------------------------------------------


def run_random(spec, seed, init, evals, q):
    rec = Recorder(spec, seed, evals)
    rng = np.random.default_rng(seed)
    for _ in range(evals):
        rec(rec.low + (rec.high - rec.low) * rng.random(len(rec.low)))
    return rec


def run_optuna(spec, seed, init, evals, q, kind):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    rec = Recorder(spec, seed, evals)
    if kind == "gp":
        sampler = optuna.samplers.GPSampler(
            seed=seed, n_startup_trials=init, deterministic_objective=spec["noise_sd"] == 0
        )
    else:
        sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=init)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    d = len(rec.low)

    def objective(trial):
        x = [trial.suggest_float(f"x{i + 1}", rec.low[i], rec.high[i]) for i in range(d)]
        return rec(x)

    study.optimize(objective, n_trials=evals)
    return rec


def run_egobox(spec, seed, init, evals, q):
    import egobox as egx

    rec = Recorder(spec, seed, evals)

    def fun(xs):
        return np.array([[rec(x)] for x in np.atleast_2d(xs)])

    xspecs = [[lo, hi] for lo, hi in zip(rec.low, rec.high)]
    kwargs = dict(n_doe=init, seed=seed)
    if q > 1:
        kwargs["qei_config"] = egx.QEiConfig(batch=q, strategy=egx.QEiStrategy.KB)
    egor = egx.Egor(xspecs, **kwargs)
    egor.minimize(fun, max_iters=math.ceil((evals - init) / q))
    return rec


def run_method(method, spec, seed, init, evals, q):
    if method == "random":
        return run_random(spec, seed, init, evals, q)
    if method == "optuna-gp":
        return run_optuna(spec, seed, init, evals, q, "gp")
    if method == "optuna-tpe":
        return run_optuna(spec, seed, init, evals, q, "tpe")
    if method == "egobox-kb4":
        return run_egobox(spec, seed, init, evals, q)
    if method == "egobox-q1":
        return run_egobox(spec, seed, init, evals, 1)
    raise ValueError(method)


# --- bookkeeping ---------------------------------------------------------------------------


def summary(bests, threshold):
    b = np.array(bests)
    return {
        "median": float(np.median(b)),
        "q1": float(np.quantile(b, 0.25)),
        "q3": float(np.quantile(b, 0.75)),
        "successes": int(np.sum(b < threshold)),
        "runs": len(bests),
        "bests": [float(v) for v in bests],
    }


def check_functions(specs):
    for s in specs:
        f = FUNCTIONS[s["function"]]
        lo, hi = np.array(s["low"]), np.array(s["high"])
        for u, want in s["checks"]:
            got = f(lo + (hi - lo) * np.array(u))
            if not math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-9):
                sys.exit(f"{s['function']} at unit {u}: this script gives {got}, egodrive {want}")


def egodrive_results(args, specs):
    if args.egodrive_json:
        report = json.loads(Path(args.egodrive_json).read_text())
    else:
        out = Path(args.cache_dir) / "egodrive.json"
        cmd = [
            args.egodrive_bin, "bench", "suite", "--init", str(args.init), "--evals", str(args.evals),
            "--q", str(args.q), "--seeds", str(args.seeds), "--json", str(out),
            "--functions", ",".join(s["function"] for s in specs),
        ]  # fmt: skip
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        report = json.loads(out.read_text())
    return {r["function"]: r for r in report["rows"]}, report


def fmt(v):
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1e5 or a < 1e-3:
        return f"{v:.3e}"
    digits = max(0, min(6, 4 - int(math.floor(math.log10(a)))))
    return f"{v:.{digits}f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--egodrive-bin", default=str(REPO / "target/release/egodrive-hpo"))
    ap.add_argument("--egodrive-json", help="read egodrive's column from this `bench suite --json` file")
    ap.add_argument("--methods", default=",".join(METHODS[1:]), help="other methods to run (comma-separated)")
    ap.add_argument("--functions", default="", help="subset of the suite (comma-separated; default all)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--init", type=int, default=20)
    ap.add_argument("--evals", type=int, default=60)
    ap.add_argument("--q", type=int, default=4)
    ap.add_argument("--cache-dir", default=str(REPO / "target/ego-suite"))
    ap.add_argument("--markdown", help="also write the table here")
    ap.add_argument("--only-run", action="store_true", help="run the methods into the cache, print nothing")
    args = ap.parse_args()

    os.makedirs(args.cache_dir, exist_ok=True)
    listing = subprocess.run(
        [args.egodrive_bin, "bench", "suite", "--list"], check=True, capture_output=True, text=True
    ).stdout
    specs = json.loads(listing)
    if args.functions:
        wanted = args.functions.split(",")
        specs = [s for s in specs if s["function"] in wanted]
    check_functions(specs)
    methods = [m for m in args.methods.split(",") if m]

    results = {}
    for m in methods:
        cache = Path(args.cache_dir) / f"{m}-i{args.init}-e{args.evals}-q{args.q}.json"
        done = json.loads(cache.read_text()) if cache.exists() else {}
        # Seed-major: an interrupted run has the same seeds on every function.
        for seed in range(args.seeds):
            for s in specs:
                key = s["function"]
                runs = done.setdefault(key, {"runs": {}})["runs"]
                if str(seed) in runs:
                    continue
                t = time.time()
                rec = run_method(m, s, seed, args.init, args.evals, args.q)
                runs[str(seed)] = {"best": rec.best_clean(), "evals": len(rec.noisy), "seconds": time.time() - t}
                cache.write_text(json.dumps(done, indent=1))
                print(f"{m} {key} seed {seed}: {runs[str(seed)]['best']:.5g} "
                      f"({runs[str(seed)]['evals']} evals, {runs[str(seed)]['seconds']:.1f} s)", file=sys.stderr)  # fmt: skip
        results[m] = {}
        for s in specs:
            runs = done.get(s["function"], {}).get("runs", {})
            bests = [runs[str(k)]["best"] for k in range(args.seeds) if str(k) in runs]
            results[m][s["function"]] = summary(bests, s["success_below"]) if bests else None
    if args.only_run:
        return

    ego_rows, ego_report = egodrive_results(args, specs)
    results["egodrive"] = {k: summary(r["bests"][: args.seeds], r["success_below"]) for k, r in ego_rows.items()}
    cols = ["egodrive"] + methods
    lines = [
        f"{args.evals} evaluations ({args.init} initial + {args.evals - args.init}; egodrive and egobox KB "
        f"in batches of q = {args.q}, Optuna and egobox q=1 one at a time), seeds 0..{args.seeds}. "
        "Each cell: median [q1, q3] of the best noiseless value, successes (runs below the threshold). "
        "Bold: the best median.",
        "",
        "| function | success below | " + " | ".join(TITLES.get(c, c) for c in cols) + " |",
        "|---|---|" + "---|" * len(cols),
    ]
    verdicts = []
    partial = []
    for s in specs:
        k = s["function"]
        have = [c for c in cols if results[c].get(k)]
        meds = {c: results[c][k]["median"] for c in have}
        best = min(meds.values())
        cells = []
        for c in cols:
            r = results[c].get(k)
            if not r:
                cells.append("–")
                continue
            med = fmt(r["median"])
            if meds[c] == best:
                med = f"**{med}**"
            cells.append(f"{med} [{fmt(r['q1'])}, {fmt(r['q3'])}] {r['successes']}/{r['runs']}")
            if r["runs"] < args.seeds:
                partial.append(f"{TITLES.get(c, c)} on {k}: {r['runs']} seeds")
        noise = f" (noise sd {s['noise_sd']:g})" if s["noise_sd"] > 0 else ""
        lines.append(f"| {k}{noise} | {fmt(s['success_below'])} | " + " | ".join(cells) + " |")
        others = [meds[c] for c in have if c != "egodrive"]
        best_other = min(others) if others else float("inf")
        if "random" in meds:
            gap = meds["random"] - min(best, best_other)
            behind = (meds["egodrive"] - best) / gap if gap > 0 else 0.0
        else:
            behind = float("nan")
        verdicts.append((k, meds["egodrive"] <= best_other, behind))
    n_best = sum(1 for _, b, _ in verdicts if b)
    lines.append("")
    lines.append(
        f"egodrive has the best median on {n_best} of {len(verdicts)} functions; behind the best by "
        + ", ".join(f"{k} {100 * g:.0f} %" for k, b, g in verdicts if not b)
        + " of the gap between the best median and random's."
        if n_best < len(verdicts)
        else f"egodrive has the best median on all {len(verdicts)} functions."
    )
    if partial:
        lines.append("")
        lines.append("Incomplete (the run was stopped before every seed ran): " + "; ".join(partial) + ".")
    table = "\n".join(lines) + "\n"
    print(table)
    if args.markdown:
        Path(args.markdown).write_text(table)
    summary_path = Path(args.cache_dir) / "table.json"
    summary_path.write_text(json.dumps({"results": results, "egodrive_report": ego_report}, indent=1))


if __name__ == "__main__":
    main()
