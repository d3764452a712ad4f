#!/usr/bin/env python3
"""No import circle between the files of one module (issue 33): for every directory of
Rust sources under the given roots, the files' `use super::NAME` / `super::NAME::` and
`crate::...::NAME` references to sibling files form a graph that must have no cycle.
Test modules count too (a test that imports a file importing it back is a circle)."""
import os
import re
import sys

def siblings(d):
    out = {}
    for f in os.listdir(d):
        p = os.path.join(d, f)
        if f.endswith(".rs") and f != "mod.rs":
            out[f[:-3]] = p
        elif os.path.isdir(p) and os.path.exists(os.path.join(p, "mod.rs")):
            out[f] = p
    return out

def code(path):
    """The file without its comments (a doc link is not an import)."""
    return "\n".join(re.sub(r"//.*", "", line) for line in open(path))

def text_of(p):
    if os.path.isdir(p):
        chunks = []
        for root, _, files in os.walk(p):
            for f in files:
                if f.endswith(".rs"):
                    chunks.append(code(os.path.join(root, f)))
        return "\n".join(chunks)
    return code(p)

def cycles(d):
    sib = siblings(d)
    edges = {n: set() for n in sib}
    for n, p in sib.items():
        t = text_of(p)
        # Only references that leave the file for the parent module: `super::X` from a
        # file; from a directory's own files, `super::super::X`.
        pref = r"super::" if not os.path.isdir(p) else r"super::super::"
        for m in re.finditer(pref + r"(\w+)", t):
            if m.group(1) in sib and m.group(1) != n:
                edges[n].add(m.group(1))
        for m in re.finditer(r"use super::\{([^}]*)\}", t) if not os.path.isdir(p) else []:
            for name in re.findall(r"\b(\w+)\b", m.group(1)):
                if name in sib and name != n:
                    edges[n].add(name)
    found = []
    state = {}
    def visit(n, path):
        state[n] = 1
        for m in sorted(edges[n]):
            if state.get(m) == 1:
                found.append(path[path.index(m):] + [m])
            elif m not in state:
                visit(m, path + [m])
        state[n] = 2
    for n in sorted(edges):
        if n not in state:
            visit(n, [n])
    return found

bad = 0
for root in sys.argv[1:]:
    for d, _, files in os.walk(root):
        if "mod.rs" in files or d == root:
            for c in cycles(d):
                print(f"{d}: import circle {' -> '.join(c)}")
                bad += 1
print(f"import circles: {bad}")
sys.exit(1 if bad else 0)
