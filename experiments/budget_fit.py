#!/usr/bin/env python3
"""Fit the error budget's model (`collide run --max-error`) on the trade studies.

Reads notes/results/trade/summary.csv (`make trade`: the time-stepped engine at k sub-steps
against the exact engine on equilibrated gases) and fits, for the pressure (Z_virial) and
for the collision rate, the size of the relative error of k sub-steps as

    ln |err| = a + b ln x + d eta,     x = c / k,

with c the exact engine's collisions per disc per step, so x the collisions per disc per
sub-step, and eta the packing fraction. Points whose error is under twice its statistical
error (noise, not bias) and saturated ones (above 35%, or past half a collision per disc per
sub-step) are left out. The residuals' standard
deviation in ln is the model's own uncertainty, which `--max-error` adds as a margin. The
sign is the mean sign of the kept errors (the time-stepped pressure falls short).

Writes core/data/error_model.json, which the binary embeds (`core/src/budget.rs`), and prints
the table of fitted against measured errors. Usage: experiments/budget_fit.py [--trade CSV]
"""
import argparse, csv, json, math, os, subprocess, sys, time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TRADE = os.path.join(ROOT, "notes", "results", "trade", "summary.csv")
OUT = os.path.join(ROOT, "core", "data", "error_model.json")


def lstsq(rows):
    """Least squares for y = a + b u + d v over (u, v, y): the normal equations, solved."""
    n = len(rows)
    s = [[0.0] * 4 for _ in range(3)]
    for u, v, y in rows:
        f = (1.0, u, v)
        for i in range(3):
            for j in range(3):
                s[i][j] += f[i] * f[j]
            s[i][3] += f[i] * y
    for c in range(3):
        p = max(range(c, 3), key=lambda r: abs(s[r][c]))
        s[c], s[p] = s[p], s[c]
        for r in range(3):
            if r != c:
                m = s[r][c] / s[c][c]
                s[r] = [a - m * b for a, b in zip(s[r], s[c])]
    coef = [s[i][3] / s[i][i] for i in range(3)]
    res = [y - (coef[0] + coef[1] * u + coef[2] * v) for u, v, y in rows]
    sigma = math.sqrt(sum(e * e for e in res) / max(1, n - 3))
    return coef, sigma, res


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trade", default=TRADE)
    ap.add_argument("--out", default=OUT)
    a = ap.parse_args()
    rows = [r for r in csv.DictReader(open(a.trade)) if r.get("k") not in (None, "", "0", "-1")
            and r["engine"] == "pinned"]
    if not rows or "rate_rel" not in rows[0]:
        sys.exit(f"{a.trade} has no sub-step rows with k, cpds and rate_rel: rerun `make trade`")
    model = {}
    table = []
    for name, col, err_col in [("pressure", "z_rel", "z_error_err"), ("rate", "rate_rel", None)]:
        pts, signs = [], []
        for r in rows:
            y, k, c, eta = float(r[col]), int(r["k"]), float(r["cpds"]), float(r["eta"])
            if err_col:
                noise = float(r[err_col])
            else:
                # Counting noise of both runs' collisions: c N S / 2 pair collisions each.
                n = float(r["input"].split("-")[1])
                noise = math.sqrt(2 * 2 / (c * n * float(r["steps"])))
            # Budgets are 1-20%: the fit keeps that region, where the error still grows as a
            # power of x (past about half a collision per disc per sub-step it saturates, at
            # 18% at packing fraction 0.1, and would bend the slope).
            if abs(y) <= 2 * noise or abs(y) > 0.35 or y == 0.0 or c / k > 0.5:
                continue
            pts.append((math.log(c / k), eta, math.log(abs(y))))
            signs.append(1 if y > 0 else -1)
        (a0, b, d), sigma, res = lstsq(pts)
        xs = [math.exp(p[0]) for p in pts]
        model[name] = dict(a=a0, b=b, d=d, sigma=sigma, sign=1 if sum(signs) > 0 else -1,
                           points=len(pts), x_range=[min(xs), max(xs)],
                           eta_range=[min(p[1] for p in pts), max(p[1] for p in pts)])
        for (u, v, y), e in zip(pts, res):
            table.append((name, v, math.exp(u), math.exp(y), math.exp(y - e)))
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    model["source"] = os.path.relpath(a.trade, ROOT)
    model["command"] = "python3 experiments/budget_fit.py"
    model["fitted"] = f"{time.strftime('%Y-%m-%d', time.gmtime())}, commit {commit}"
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(model, f, indent=2)
        f.write("\n")
    print("| quantity | eta | collisions/disc/sub-step | measured | fitted |\n|---|---|---|---|---|")
    for name, eta, x, y, fit in sorted(table):
        print(f"| {name} | {eta} | {x:.4g} | {y:.3%} | {fit:.3%} |")
    for name in ("pressure", "rate"):
        m = model[name]
        print(f"{name}: |err| = exp({m['a']:.3f}) x^{m['b']:.3f} exp({m['d']:.3f} eta), "
              f"sigma {m['sigma']:.3f} in ln, {m['points']} points", file=sys.stderr)


if __name__ == "__main__":
    main()
