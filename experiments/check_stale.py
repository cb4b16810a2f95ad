#!/usr/bin/env python3
"""No chart in README.md or notes/benchmarks.md comes from results that today's code would no
longer give. Each chart's results folder names the commit that made it (`commit:` in its
machine.txt, or `commit <hash>` / `at <hash>` in a Markdown file beside it); the folder is
stale when a speed epoch of notes/results/epochs.txt (a commit that changed the bits or a
bench figure) came after that commit. The rule, and why refactors never trip it, is written
at the top of epochs.txt and in notes/benchmarks.md.

With the git history it asks git which epochs came after a folder's commit; without it (a
shallow clone) it compares the epochs' times with the `finished:` time of the folder's
machine.txt, and a folder with neither is an error, not a pass.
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
            commit, day, hour, what = line.split(None, 3)
            out.append((commit, f"{day} {hour}", what))
    return out


def machine_field(folder, key):
    """The value of `key:` in the folder's machine.txt (what a sweep writes), or None."""
    m = os.path.join(folder, "machine.txt")
    if os.path.exists(m):
        for line in open(m):
            if line.startswith(key + ":"):
                return line.split(":", 1)[1].strip()
    return None


def folder_finished(folder):
    """When a sweep finished (`finished: 2026-12-22 07:50 UTC`), or None."""
    finished = machine_field(folder, "finished")
    return finished.replace("UTC", "").strip() if finished else None


def folder_commit(folder):
    commit = machine_field(folder, "commit")
    if commit:
        return commit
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
    history = all(known(e) for e, _, _ in eps)
    bad = 0
    seen = set()
    for page, chart, folder in charts():
        if (page, chart) in seen:
            continue
        seen.add((page, chart))
        if not os.path.exists(os.path.join(ROOT, chart)):
            print(f"{page}: {chart} does not exist")
            bad += 1
            continue
        commit, finished = folder_commit(folder), folder_finished(folder)
        if history and commit and known(commit):
            newer = [(e, d, w) for e, d, w in eps if after(e, commit)]
            made = f"at {commit}"
        elif finished:
            # No history here (a shallow clone): the times decide ("YYYY-MM-DD HH:MM" sorts).
            newer = [(e, d, w) for e, d, w in eps if d > finished]
            made = f"at {commit}, finished {finished}"
        else:
            print(f"{page}: {chart}: its folder names no commit this history has ({commit}) "
                  "and no finishing time")
            bad += 1
            continue
        if newer:
            e, d, w = newer[-1]
            print(f"{page}: {chart} was made {made}, before the speed epoch {e} ({d}: {w}); "
                  f"rerun its study")
            bad += 1
        else:
            print(f"{page}: {chart}: fresh (made {made}, no speed epoch since)")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
