#!/usr/bin/env python3
"""Lists the Rust functions longer than N lines (default 100) in the workspace's sources:
`scripts/long-fns.py [N]`; exits 1 if there is one (CI runs it: no function over 100 lines). A function's length runs from its `fn` line to its closing brace
(found by brace depth; braces in strings and comments are skipped roughly, which is enough for
a style check)."""
import pathlib
import re
import sys

limit = int(sys.argv[1]) if len(sys.argv) > 1 else 100
root = pathlib.Path(__file__).resolve().parent.parent
fn_re = re.compile(r"^\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?fn\s+(\w+)")
found = []
for path in sorted(root.glob("*/src/**/*.rs")) + sorted(root.glob("*/tests/**/*.rs")) + sorted(root.glob("examples/**/*.rs")):
    if "target" in path.parts:
        continue
    lines = path.read_text().splitlines()
    i = 0
    while i < len(lines):
        m = fn_re.match(lines[i])
        if not m:
            i += 1
            continue
        depth, started, j = 0, False, i
        while j < len(lines):
            code = re.sub(r'"(\\.|[^"\\])*"|//.*$', "", lines[j])
            if not started and ";" in code and "{" not in code:
                break  # a declaration without a body
            depth += code.count("{") - code.count("}")
            started |= "{" in code
            if started and depth <= 0:
                break
            j += 1
        n = j - i + 1
        if started and n > limit:
            found.append((n, f"{path.relative_to(root)}:{i + 1}", m.group(6)))
        i += 1
for n, where, name in sorted(found, reverse=True):
    print(f"{n:5} {where} {name}")
print(f"{len(found)} functions over {limit} lines")
sys.exit(1 if found else 0)
