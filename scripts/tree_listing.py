#!/usr/bin/env python3
"""The tree listing of README.md: every file git tracks, folder by folder.

    scripts/tree_listing.py            print the listing
    scripts/tree_listing.py --check    exit 1 unless README.md holds exactly it
    scripts/tree_listing.py --write    rewrite the listing in README.md

The listing is the fenced block after the line "Every tracked file:".
Outside a git checkout (a source tarball) --check has nothing to compare
and exits 0 with a note.
"""
import pathlib
import subprocess
import sys
import textwrap

ROOT = pathlib.Path(__file__).resolve().parent.parent
MARKER = "Every tracked file:"


def tracked_files():
    out = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True)
    return sorted(f for f in out.stdout.splitlines() if f)


def listing(files):
    folders = {}
    for f in files:
        folder, _, name = f.rpartition("/")
        folders.setdefault(folder, []).append(name)
    lines = []
    width = max(len(k) for k in folders) + 2
    for folder in sorted(folders):
        label = (folder + "/") if folder else "./"
        body = textwrap.wrap(" ".join(sorted(folders[folder])), 100 - width, break_on_hyphens=False)
        for i, chunk in enumerate(body):
            lines.append(f"{label if i == 0 else '':<{width}}{chunk}")
    return "\n".join(lines)


def readme_parts(text):
    head, sep, rest = text.partition(MARKER + "\n\n```\n")
    if not sep:
        raise SystemExit(f"README.md has no '{MARKER}' block")
    block, sep2, tail = rest.partition("\n```")
    if not sep2:
        raise SystemExit("README.md: the tree listing block is not closed")
    return head + sep, block, sep2 + tail


def main():
    mode = sys.argv[1] if len(sys.argv) > 1 else ""
    try:
        files = tracked_files()
    except (OSError, subprocess.CalledProcessError):
        if mode == "--check":
            print("tree_listing: not a git checkout, nothing to check")
            return 0
        raise
    want = listing(files)
    if mode == "":
        print(want)
        return 0
    readme = ROOT / "README.md"
    head, block, tail = readme_parts(readme.read_text())
    if mode == "--write":
        readme.write_text(head + want + tail)
        return 0
    if mode == "--check":
        if block == want:
            print(f"tree_listing: README.md lists the {len(files)} tracked files")
            return 0
        have = set(block.split())
        names = {f.rpartition("/")[2] for f in files} | {f.rpartition("/")[0] + "/" for f in files if "/" in f}
        print("tree_listing: README.md's tree listing differs from git ls-files; run scripts/tree_listing.py --write")
        print("  in git, not in README:", sorted(names - have))
        print("  in README, not in git:", sorted(have - names - {"./"}))
        return 1
    raise SystemExit(f"unknown option {mode} (use --check or --write)")


if __name__ == "__main__":
    sys.exit(main())
