#!/usr/bin/env python3
"""Fit the error budget's model (`collide run --max-error`) on the trade studies.

Reads notes/results/trade/summary.csv (`make trade`: the time-stepped engine at k sub-steps
against the exact engine on equilibrated gases) and fits, for the pressure (Z_virial) and
for the collision rate, the size of the relative error of k sub-steps as

    |err| = exp(a + b ln x + sum_i d_i f_i(eta)) + C (x / (eta g))^2,     x = c / k,

with c the exact engine's collisions per disc per step, so x the collisions per disc per
sub-step, eta the packing fraction, g Henderson's contact value, and the f_i one of the
families below (`Term` in core/src/measure/budget.rs). The second term is the collisions a
sub-step misses because the pair passed through each other between two sampling instants: a
disc moves x / (eta g) of a mean-free-path-scaled diameter a sub-step, and a pair whose
relative path within a sub-step is d diameters misses the grazing collisions, a fraction
d^2 / 24 of them for an impact parameter spread evenly (so it rules the collision rate of a
dilute gas: at packing fraction 0.05 the rate's error grows as x^1.5, not x). Each family is
fitted with and without it (C = 0), and the one whose predictions of a packing fraction left
out of the fit, each in turn, are closest (root mean square in ln) is kept, so that the choice
rewards what carries to gases the fit never saw rather than what bends to the points it saw;
without the second term the fit is linear least squares, with it Gauss-Newton from the
linear fit (Levenberg's damping, pure Python: CI refits it). Points whose
error is under twice its statistical error (noise, not bias) and saturated ones (above 35%,
or past half a collision per disc per sub-step) are left out. The residuals' standard
deviation in ln is the model's own uncertainty, which `--max-error` adds as a margin. The
sign is the mean sign of the kept errors (the time-stepped pressure falls short).

Writes core/data/error_model.json, which the binary embeds (`core/src/budget.rs`), and prints
the families' cross-validated spreads and the table of fitted against measured errors.
Usage: experiments/budget_fit.py [--trade CSV] [--out JSON]
"""
import argparse, csv, json, math, os, subprocess, sys, time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TRADE = os.path.join(ROOT, "notes", "results", "trade", "summary.csv")
OUT = os.path.join(ROOT, "core", "data", "error_model.json")


def contact(eta):
    """Henderson's contact value g(sigma) of a hard-disc fluid."""
    return (1 - 7 * eta / 16) / (1 - eta) ** 2


def zc(eta):
    """(Z - 1) / Z with Henderson's Z: the collisional share of the pressure."""
    z = (1 + eta * eta / 8) / (1 - eta) ** 2
    return (z - 1) / z


# The functions of the packing fraction (core/src/measure/budget.rs, `Term`), and the families
# of them weighed: the mean free path in diameters goes as 1 / (eta g), which ln_eta + ln_g
# span; the others are the plain polynomial alternatives.
TERMS = {"eta": lambda e: e, "eta2": lambda e: e * e, "ln_eta": math.log,
         "ln_g": lambda e: math.log(contact(e)), "ln_zc": lambda e: math.log(zc(e))}
FAMILIES = [["eta"], ["ln_eta"], ["eta", "ln_eta"], ["ln_eta", "ln_g"], ["ln_eta", "ln_zc"],
            ["eta", "eta2"], ["ln_g"]]


def lstsq(rows):
    """Least squares for y = sum_j c_j f_j over (f, y): the normal equations, solved. Returns
    the coefficients, the residuals' standard deviation (with the parameters' degrees of
    freedom taken off) and the residuals."""
    n, m = len(rows), len(rows[0][0])
    normal = [([sum(f[i] * f[j] for f, _ in rows) for j in range(m)],
               sum(f[i] * y for f, y in rows)) for i in range(m)]
    coef = solve(normal)
    res = [y - sum(c * v for c, v in zip(coef, f)) for f, y in rows]
    sigma = math.sqrt(sum(e * e for e in res) / max(1, n - m))
    return coef, sigma, res


def features(u, eta, terms):
    return [1.0, u] + [TERMS[t](eta) for t in terms]


def linear(coef, u, eta, terms):
    """The log-linear part a + b u + sum_i d_i f_i(eta) of a fit's prediction."""
    return sum(c * f for c, f in zip(coef, features(u, eta, terms)))


def through(x, eta):
    """The squared relative path of a sub-step, (x / (eta g))^2: the pass-through term."""
    return (x / (eta * contact(eta))) ** 2


def fit(pts, terms, passes):
    """Fit ln |err| over pts (ln x, eta, ln |err|): the coefficients [a, b, d_i...], C (0
    without the pass-through term), the residuals' spread (degrees of freedom taken off), and
    the prediction in ln."""
    coef, sigma, _ = lstsq([(features(u, v, terms), y) for u, v, y in pts])
    if not passes:
        return coef, 0.0, sigma, lambda u, v: linear(coef, u, v, terms)

    def pred(p, u, v):
        lin = linear(p[:-1], u, v, terms)
        return math.log(math.exp(lin) + math.exp(p[-1]) * through(math.exp(u), v))

    def cost(p):
        return sum((y - pred(p, u, v)) ** 2 for u, v, y in pts)

    p, lam = coef + [math.log(0.01)], 1e-3
    c0 = cost(p)
    for _ in range(300):
        jac, res = [], []
        for u, v, y in pts:
            base = pred(p, u, v)
            row = []
            for j in range(len(p)):
                q = list(p)
                q[j] += 1e-6 * max(1.0, abs(p[j]))
                row.append((pred(q, u, v) - base) / (q[j] - p[j]))
            jac.append(row)
            res.append(y - base)
        m = len(p)
        normal = [([sum(r[a] * r[b] for r in jac) + (lam if a == b else 0.0) for b in range(m)],
                   sum(r[a] * e for r, e in zip(jac, res))) for a in range(m)]
        step = solve(normal)
        q = [a + b for a, b in zip(p, step)]
        c1 = cost(q)
        if c1 < c0:
            done = c0 - c1 < 1e-13
            p, c0, lam = q, c1, lam / 3
            if done:
                break
        else:
            lam *= 10
            if lam > 1e10:
                break
    sigma = math.sqrt(c0 / max(1, len(pts) - len(p)))
    return p[:-1], math.exp(p[-1]), sigma, lambda u, v: pred(p, u, v)


def solve(normal):
    """The normal equations [(row, rhs)] solved by elimination with partial pivoting."""
    m = len(normal)
    s = [list(r) + [b] for r, b in normal]
    for c in range(m):
        p = max(range(c, m), key=lambda r: abs(s[r][c]))
        s[c], s[p] = s[p], s[c]
        for r in range(m):
            if r != c:
                k = s[r][c] / s[c][c]
                s[r] = [a - k * b for a, b in zip(s[r], s[c])]
    return [s[i][m] / s[i][i] for i in range(m)]


def held_out(pts, terms, passes):
    """Root mean square in ln of each packing fraction's points predicted by the fit on the
    others (None where a fit would have fewer points than parameters)."""
    errs = []
    for eta in sorted({p[1] for p in pts}):
        train = [p for p in pts if p[1] != eta]
        if len(train) <= len(terms) + 3 + passes:
            return None
        _, _, _, pred = fit(train, terms, passes)
        errs += [y - pred(u, v) for u, v, y in pts if v == eta]
    return math.sqrt(sum(e * e for e in errs) / len(errs))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trade", default=TRADE)
    ap.add_argument("--out", default=OUT)
    a = ap.parse_args()
    every = list(csv.DictReader(open(a.trade)))
    rows = [r for r in every if r.get("k") not in (None, "", "0", "-1")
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
        scored = []
        for terms in FAMILIES:
            for passes in (False, True):
                cv = held_out(pts, terms, passes)
                if cv is not None:
                    scored.append((cv, len(terms) + passes, terms, passes))
                    print(f"{name}: terms {'+'.join(terms)}{' + pass-through' if passes else ''}: "
                          f"held-out rms {cv:.3f} in ln", file=sys.stderr)
        cv, _, terms, passes = min(scored, key=lambda t: (round(t[0], 6), t[1]))
        coef, c_pass, sigma, pred = fit(pts, terms, passes)
        res = [y - pred(u, v) for u, v, y in pts]
        a0, b = coef[0], coef[1]
        xs = [math.exp(p[0]) for p in pts]
        model[name] = dict(a=a0, b=b, terms=[dict(term=t, coef=c) for t, c in zip(terms, coef[2:])],
                           pass_through=c_pass, sigma=sigma, held_out_rms=cv, sign=1 if sum(signs) > 0 else -1,
                           points=len(pts), x_range=[min(xs), max(xs)],
                           eta_range=[min(p[1] for p in pts), max(p[1] for p in pts)])
        for (u, v, y), e in zip(pts, res):
            table.append((name, v, math.exp(u), math.exp(y), math.exp(y - e)))
    # The contact value the exact runs measured, over Henderson's (Z = 1 + 2 eta g in 2-D):
    # Enskog's collision rate with it bounds a pilot's count from below (`enskog_rate`). It
    # is Henderson's within 1% up to 0.6, and 0.78 of it at 0.7, where the fluid's equation
    # of state no longer holds (liquid-hexatic coexistence) and a gas from a lattice stays
    # ordered: Henderson's rate there is 1.27x the exact engine's.
    exact_rows = [r for r in every if r["config"] == "exact T=1"]
    by_eta = {}
    for r in exact_rows:
        eta = float(r["eta"])
        by_eta.setdefault(eta, []).append((float(r["z"]) - 1) / (2 * eta) / contact(eta))
    model["contact"] = [[eta, sum(v) / len(v)] for eta, v in sorted(by_eta.items())]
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
    for name, eta, x, y, fitted in sorted(table):
        print(f"| {name} | {eta} | {x:.4g} | {y:.3%} | {fitted:.3%} |")
    for name in ("pressure", "rate"):
        m = model[name]
        dens = " + ".join(f"{w['coef']:.3f} {w['term']}" for w in m["terms"])
        print(f"{name}: |err| = exp({m['a']:.3f} + {m['b']:.3f} ln x + {dens}) + {m['pass_through']:.4f} "
              f"(x / (eta g))^2, sigma {m['sigma']:.3f} "
              f"in ln (held out {m['held_out_rms']:.3f}), {m['points']} points", file=sys.stderr)


if __name__ == "__main__":
    main()
