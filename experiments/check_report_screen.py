#!/usr/bin/env python3
"""A report's first screen shows a chart: each REPORT.html is laid out by headless chromium
at 1280 x 800, as a reader's browser would, and the top of its first chart must leave at least
MIN_VISIBLE pixels of it on that screen. A screenshot of the screen is written beside each
report (`REPORT.first-screen.png`) for a person to look at.

The position comes from the browser itself: a copy of the page gets a script that writes the
first chart's top (getBoundingClientRect) into the document, which `--dump-dom` prints after
the layout. Run by .ci/run on the quick sweep's and the trade's reports.

Usage: experiments/check_report_screen.py REPORT.html [REPORT.html ...]
"""
import os, re, shutil, subprocess, sys, tempfile

WIDTH, HEIGHT, MIN_VISIBLE = 1280, 800, 200
PROBE = ("<script>var i = document.querySelector('figure img');"
         "document.body.setAttribute('data-first-chart-top',"
         " i ? String(Math.round(i.getBoundingClientRect().top)) : 'none');</script>")


def browser():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return name
    sys.exit("check_report_screen: no chromium here (Debian: apt-get install chromium)")


def chrome(exe, *args):
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
           f"--window-size={WIDTH},{HEIGHT}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def first_chart_top(exe, report):
    html = open(report, encoding="utf-8").read()
    with tempfile.TemporaryDirectory() as tmp:
        probe = os.path.join(tmp, "probe.html")
        with open(probe, "w", encoding="utf-8") as f:
            f.write(html.replace("</body>", PROBE + "</body>"))
        dom = chrome(exe, "--virtual-time-budget=5000", "--dump-dom", "file://" + probe).stdout
    m = re.search(r'data-first-chart-top="([^"]+)"', dom)
    if not m:
        sys.exit(f"{report}: chromium printed no layout (is it working?)")
    return None if m.group(1) == "none" else int(m.group(1))


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    exe = browser()
    bad = 0
    for report in sys.argv[1:]:
        shot = os.path.splitext(report)[0] + ".first-screen.png"
        chrome(exe, f"--screenshot={os.path.abspath(shot)}", "file://" + os.path.abspath(report))
        top = first_chart_top(exe, os.path.abspath(report))
        if top is None:
            print(f"{report}: no chart at all")
            bad += 1
        elif top > HEIGHT - MIN_VISIBLE:
            print(f"{report}: the first chart starts {top} px down; the first {WIDTH} x {HEIGHT} "
                  f"screen shows {max(0, HEIGHT - top)} px of it, fewer than {MIN_VISIBLE}")
            bad += 1
        else:
            print(f"{report}: first chart at {top} px, {HEIGHT - top} px of it on the first "
                  f"screen ({shot})")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
