#!/usr/bin/env python3
"""The module graph of each crate, and a check that it has no circle.

A crate's modules are the files and folders directly under its src/ (lib.rs excluded); module
A imports B when code (not a comment) under A names `crate::B`. Prints one line per module:
`A -> B, C`. Exits 1, naming the circle, when some module reaches itself.

    scripts/module-graph.py            every crate, check only (prints circles)
    scripts/module-graph.py --print    the graph too (ARCHITECTURE.md copies it)
    scripts/module-graph.py --check-doc ARCHITECTURE.md   also fail when the copy there is stale
"""
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
CRATES = ["shared", "runtime", "runtime-c", "sim-host", "ipc", "node", "hpo-host/study", "hpo-host/ppo"]
NAME = re.compile(r"\bcrate::([a-z_][a-z0-9_]*)")


def code_lines(path):
    for line in path.read_text().splitlines():
        s = line.strip()
        if s.startswith("//"):
            continue
        yield line.split("//")[0] if "//" in line and '"' not in line else line


def graph(src):
    modules = sorted(
        p.stem if p.is_file() else p.name
        for p in src.iterdir()
        if (p.suffix == ".rs" and p.name not in ("lib.rs", "main.rs")) or (p.is_dir() and p.name != "bin")
    )
    edges = {m: set() for m in modules}
    for m in modules:
        files = [src / f"{m}.rs"] if (src / f"{m}.rs").exists() else []
        if (src / m).is_dir():
            files += sorted((src / m).rglob("*.rs"))
        for f in files:
            for line in code_lines(f):
                for b in NAME.findall(line):
                    if b != m and b in edges:
                        edges[m].add(b)
    return edges


def circle(edges):
    state = {}
    stack = []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for b in sorted(edges[m]):
            if state.get(b) == "open":
                return stack[stack.index(b):] + [b]
            if b not in state:
                found = visit(b)
                if found:
                    return found
        stack.pop()
        state[m] = "done"
        return None

    for m in sorted(edges):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def main():
    show = "--print" in sys.argv
    bad = False
    text = []
    for crate in CRATES:
        edges = graph(ROOT / crate / "src")
        text.append(f"{crate}/")
        for m in sorted(edges):
            deps = ", ".join(sorted(edges[m])) or "(none)"
            text.append(f"  {m} -> {deps}")
        c = circle(edges)
        if c:
            bad = True
            print(f"{crate}: import circle {' -> '.join(c)}", file=sys.stderr)
    if show:
        print("\n".join(text))
    if "--check-doc" in sys.argv:
        doc = (ROOT / sys.argv[sys.argv.index("--check-doc") + 1]).read_text()
        block = doc.split("## Module graphs", 1)[-1].split("```\n", 1)[-1].split("```", 1)[0]
        if block.strip() != "\n".join(text).strip():
            bad = True
            print("the module graphs in the doc are stale: paste `scripts/module-graph.py --print`", file=sys.stderr)
    if bad:
        sys.exit(1)
    if not show:
        print("module graphs: no import circle in " + ", ".join(CRATES))


if __name__ == "__main__":
    main()
