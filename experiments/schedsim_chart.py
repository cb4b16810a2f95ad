#!/usr/bin/env python3
"""Chart schedsim's tile rows: share of ideal against workers, one line per tile count, as an
SVG (no plotting library needed).

Usage: experiments/schedsim_chart.py SCHEDSIM_OUTPUT.md OUT.svg [--title TEXT]
(the output of `experiments/schedsim.py LOG --tiles ... --only-tiles`; the rows marked
"(the engine)" are drawn).
"""
import argparse, collections, re

ap = argparse.ArgumentParser()
ap.add_argument("table")
ap.add_argument("out")
ap.add_argument("--title", default="cost model: share of ideal")
a = ap.parse_args()
lines = collections.defaultdict(dict)
for row in open(a.table):
    m = re.match(r"\| (\d+) \| (\d+) tiles \| .*\(the engine\) \| [\d.]+ \| [\d.]+ \| ([\d.]+)% \|", row)
    if m:
        lines[int(m.group(2))][int(m.group(1))] = float(m.group(3))
W, H, L, B = 640, 400, 60, 50
workers = sorted({t for d in lines.values() for t in d})
xs = {t: L + (W - L - 20) * i / max(len(workers) - 1, 1) for i, t in enumerate(workers)}
y = lambda v: H - B - (H - B - 30) * v / 100
colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]
out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
       f'<rect width="{W}" height="{H}" fill="white"/>',
       f'<text x="{W / 2}" y="18" text-anchor="middle" font-size="14">{a.title}</text>']
for v in range(0, 101, 20):
    out.append(f'<line x1="{L}" x2="{W - 20}" y1="{y(v)}" y2="{y(v)}" stroke="#ddd"/>')
    out.append(f'<text x="{L - 6}" y="{y(v) + 4}" text-anchor="end">{v}%</text>')
for t, x in xs.items():
    out.append(f'<text x="{x}" y="{H - B + 18}" text-anchor="middle">{t}</text>')
out.append(f'<text x="{W / 2}" y="{H - 10}" text-anchor="middle">workers</text>')
for i, (tiles, d) in enumerate(sorted(lines.items())):
    c = colors[i % len(colors)]
    pts = " ".join(f"{xs[t]},{y(v)}" for t, v in sorted(d.items()))
    out.append(f'<polyline points="{pts}" fill="none" stroke="{c}" stroke-width="2"/>')
    for t, v in d.items():
        out.append(f'<circle cx="{xs[t]}" cy="{y(v)}" r="3" fill="{c}"/>')
    out.append(f'<text x="{W - 140}" y="{40 + 16 * i}" fill="{c}">{tiles} tile(s) per row</text>')
out.append("</svg>")
open(a.out, "w").write("\n".join(out))
