#!/usr/bin/env python3
"""No chart in README.md or notes/benchmarks.md comes from results that today's code would no
longer give. Each chart's results folder names the commit that made it (`commit:` in its
machine.txt, or `commit <hash>` / `at <hash>` in a Markdown file beside it); the folder is
stale when a speed epoch of notes/results/epochs.txt (a commit that changed the bits or a
bench figure) came after that commit. The rule, and why refactors never trip it, is written
at the top of epochs.txt and in notes/benchmarks.md.

Needs the git history (a shallow clone that lacks a commit is an error, not a pass).
Usage: experiments/check_stale.py
"""
import os, re, subprocess, sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAGES = ["README.md", os.path.join("notes", "benchmarks.md")]


def git(*args):
    return subprocess.run(["git", "-C", ROOT, *args], capture_output=True, text=True)


def epochs():
    out = []
    for line in open(os.path.join(ROOT, "notes", "results", "epochs.txt")):
        line = line.strip()
        if line and not line.startswith("#"):
            commit, date, what = line.split(None, 2)
            out.append((commit, date, what))
    return out


def folder_commit(folder):
    m = os.path.join(folder, "machine.txt")
    if os.path.exists(m):
        for line in open(m):
            if line.startswith("commit:"):
                return line.split(":", 1)[1].strip()
    for name in sorted(os.listdir(folder)):
        if name.endswith(".md"):
            hit = re.search(r"\b(?:commit|at) ([0-9a-f]{7,40})\b", open(os.path.join(folder, name)).read())
            if hit:
                return hit.group(1)
    return None


def charts():
    """(page, chart path, its results folder) for every image under notes/results."""
    for page in PAGES:
        base = os.path.dirname(os.path.join(ROOT, page))
        for target in re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", open(os.path.join(ROOT, page)).read()):
            path = os.path.normpath(os.path.join(base, target))
            if os.sep + os.path.join("notes", "results") + os.sep in path:
                yield page, os.path.relpath(path, ROOT), os.path.dirname(path)


def known(commit):
    return git("cat-file", "-e", commit + "^{commit}").returncode == 0


def after(epoch, commit):
    """Whether `epoch` came after `commit`: `commit` is an ancestor of it and not it."""
    if git("merge-base", "--is-ancestor", commit, epoch).returncode != 0:
        return False
    return git("rev-parse", commit).stdout != git("rev-parse", epoch).stdout


def main():
    eps = epochs()
    missing = [e for e, _, _ in eps if not known(e)]
    if missing:
        sys.exit(f"check_stale: the history lacks epoch commits {missing} (a shallow clone? "
                 "fetch the history: git fetch --unshallow)")
    bad = 0
    seen = set()
    for page, chart, folder in charts():
        if not os.path.exists(os.path.join(ROOT, chart)):
            print(f"{page}: {chart} does not exist")
            bad += 1
            continue
        commit = folder_commit(folder)
        if commit is None or not known(commit):
            print(f"{page}: {chart}: its folder names no commit this history has ({commit})")
            bad += 1
            continue
        newer = [(e, d, w) for e, d, w in eps if after(e, commit)]
        key = (page, chart)
        if key in seen:
            continue
        seen.add(key)
        if newer:
            e, d, w = newer[-1]
            print(f"{page}: {chart} was made at {commit}, before the speed epoch {e} ({d}: {w}); "
                  f"rerun its study")
            bad += 1
        else:
            print(f"{page}: {chart}: fresh (made at {commit}, no speed epoch since)")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
