#!/usr/bin/env python3
"""Checks that every #include follows the library layering of DESIGN.md 2.

A folder may include only from itself and from the folders it depends on
(directly or through another allowed folder); the plain C++ folders may not
include torch at all, and losses/ nothing of the project. Prints every
violation as FILE:LINE and exits 1 when there is one.

    scripts/check_include_direction.py [ROOT]
"""
import pathlib
import re
import sys

# Direct dependencies of each library folder (DESIGN.md 2); the check
# allows their transitive closure.
DEPENDS = {
    "core": [],
    "scenario": ["core"],
    "rollout": ["scenario"],
    "sim": ["rollout"],
    "models": ["rollout"],
    "planner": ["sim", "models"],
    "losses": [],
    "awm": ["models", "rollout", "losses"],
    "train": ["planner", "awm", "losses"],
    "cli": ["train"],
    "tests": ["cli"],
}
# Folders that must compile without torch headers.
TORCH_FREE = {"core", "scenario", "rollout", "sim"}
TORCH_HEADER = re.compile(r"#\s*include\s*<(torch|ATen|c10|caffe2)/")
PROJECT_HEADER = re.compile(r'#\s*include\s*"([a-z_0-9]+)/[^"]+"')


def closure(folder):
    seen, todo = set(), [folder]
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        todo.extend(DEPENDS[f])
    return seen


def violations(root):
    out = []
    for folder in DEPENDS:
        allowed = closure(folder)
        for path in sorted((root / folder).rglob("*")):
            if path.suffix not in (".h", ".cpp", ".in"):
                continue
            for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                where = f"{path.relative_to(root)}:{number}"
                m = PROJECT_HEADER.search(line)
                if m and m.group(1) in DEPENDS and m.group(1) not in allowed:
                    out.append(f"{where}: {folder}/ may not include from {m.group(1)}/ "
                               f"(allowed: {', '.join(sorted(allowed))}): {line.strip()}")
                if folder in TORCH_FREE and TORCH_HEADER.search(line):
                    out.append(f"{where}: {folder}/ is plain C++ and may not include torch: {line.strip()}")
    return out


def main():
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).parent.parent).resolve()
    missing = [f for f in DEPENDS if not (root / f).is_dir()]
    if missing:
        print(f"check_include_direction: no folder {', '.join(missing)} under {root}", file=sys.stderr)
        return 2
    found = violations(root)
    for v in found:
        print(v)
    print(f"check_include_direction: {len(found)} violation(s) in {root}")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
