#!/usr/bin/env python3
"""Module graph of a Rust crate, and the cycles in it.

    python3 tools/module_graph.py crates/aagc-data/src            # exit 1 and print any cycle
    python3 tools/module_graph.py crates/*/src                    # several crates, one after the other
    python3 tools/module_graph.py crates/aagc-data --edges        # also list the edges (a crate folder works too)
    python3 tools/module_graph.py crates/aagc-data/src --folders  # also check folders as units

Python 3 standard library only. Exit status: 0 no cycle, 1 a cycle in some crate, 2 bad usage.

What a module is
- `src/lib.rs` (else `src/main.rs`) is the crate root `crate`; `src/a.rs` and `src/a/mod.rs` are `a`;
  `src/a/b.rs` is `a::b`; an inline `mod x { ... }` is a child `x` of the module it is written in.
  `src/bin/` holds other crates and is skipped; so is `src/main.rs` when there is a `src/lib.rs`.
- A module named `tests` (inline or a file, the unit tests of a module) counts as part of its
  parent: test code is held to the same layering as the code it tests, so a test that imports a
  module which imports the tested one is a cycle.

What an edge is
- Module M refers to module N when M's code (comments and string literals removed) has
  - a `use` path (`use crate::a::b::{self, X};`, `use super::x;`, `use child::Y;`, `use super::*;`),
  - a path in code starting with `crate::`, `self::` or `super::` (`crate::pickle::load_file(..)`),
  - or a path starting with the name of one of M's child modules (`compose::generate_frames(..)`).
  The path names the deepest module it reaches (`crate::a::b::X` → `a::b` when `b` is a module).
  A name a module imports or re-exports (`pub use limits::JOINT_LIMITS;`, `use error::DataError;`)
  is followed to where it comes from, so `crate::DataError` is an edge to `error`, not to the root.
  A re-export itself (`pub use`, `pub(crate) use`, ...) is namespace plumbing, not an edge of the
  module that writes it: `lib.rs` re-exporting `error::DataError` does not make the crate root
  depend on `error`. A private `use` is an edge (the module's own code needs the name).
  Paths into other crates (`aagc_body::...`, `std::...`) are not edges.
- `mod x;` declarations are not edges. Doc comments are not code: with `--doc-links`, paths in
  doc comments (intra-doc links such as ``[`crate::a::X`]``) count too, except between a module
  and its ancestors (a crate doc listing its modules, a child linking the parent's overview).

What a cycle is
- A strongly connected set of modules is reported when it holds two modules of which neither is
  an ancestor of the other. A parent and its child referring to each other (a folder's `mod.rs`
  calling a child, the child using `super::` items of `mod.rs`) is not a cycle by itself: the two
  are one unit seen from outside. But a cycle *through* a parent's own items is reported (`a::x`
  uses an item defined in `a/mod.rs`, which calls `a::y`, which uses `a::x`): a file is the unit,
  so move what the children share out of `mod.rs` into a child.
- `--folders` also checks every folder as one unit: an edge `a::x → b::y` counts as `a → b`
  between the children of the deepest common ancestor, and any cycle among those is reported
  (for example `a::x → b` and `b → a::y` is no cycle between modules but one between `a` and `b`).
  This is stricter than the default and is off unless asked for.

Granularity is the file, not the item: two unrelated items in one file count as one module.
"""

import argparse
import bisect
import os
import re
import sys
from collections import defaultdict, deque

IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
KEYWORDS = {
    "as", "async", "await", "break", "const", "continue", "crate", "dyn", "else", "enum", "extern",
    "false", "fn", "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub",
    "ref", "return", "self", "Self", "static", "struct", "super", "trait", "true", "type", "unsafe",
    "use", "where", "while",
}


# ---------------------------------------------------------------------------------------------
# Source cleaning.

def clean(text):
    """Returns (code, docs): `code` is `text` with comments and string/char literals blanked
    (newlines kept, so offsets and line numbers stay), `docs` the same size holding only the
    text of doc comments (`///`, `//!`, `/** */`, `/*! */`)."""
    n = len(text)
    code = list(text)
    docs = [" " if c != "\n" else "\n" for c in text]
    i = 0

    def blank(a, b, keep_doc=False):
        for k in range(a, b):
            if text[k] != "\n":
                code[k] = " "
                if keep_doc:
                    docs[k] = text[k]

    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            is_doc = text.startswith("///", i) and not text.startswith("////", i) or text.startswith("//!", i)
            blank(i, j, keep_doc=is_doc)
            i = j
        elif text.startswith("/*", i):
            is_doc = (text.startswith("/**", i) and not text.startswith("/**/", i)) or text.startswith("/*!", i)
            depth, j = 1, i + 2
            while j < n and depth:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            blank(i, j, keep_doc=is_doc)
            i = j
        elif c in "rb" and re.match(r'(br|r|b)?#*"', text[i:i + 260]) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            m = re.match(r'(br|rb|r|b)?(#*)"', text[i:])
            prefix, hashes = m.group(1) or "", m.group(2)
            j = i + m.end()
            if "r" in prefix:
                end = text.find('"' + hashes, j)
                j = n if end < 0 else end + 1 + len(hashes)
            else:
                while j < n and text[j] != '"':
                    j += 2 if text[j] == "\\" else 1
                j += 1
            blank(i, j)
            i = j
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            blank(i, j + 1)
            i = j + 1
        elif c == "'":
            # A char literal ('a', '\n', '\u{1F600}') or a lifetime ('a).
            m = re.match(r"'(\\(u\{[0-9a-fA-F]+\}|x[0-9a-fA-F]{2}|.)|[^\\'])'", text[i:i + 14])
            if m:
                blank(i, i + m.end())
                i += m.end()
            else:
                i += 1
        else:
            i += 1
    return "".join(code), "".join(docs)


def line_starts(text):
    return [0] + [m.end() for m in re.finditer("\n", text)]


def line_of(starts, pos):
    return bisect.bisect_right(starts, pos)


def matching_brace(code, open_pos):
    depth = 0
    for k in range(open_pos, len(code)):
        if code[k] == "{":
            depth += 1
        elif code[k] == "}":
            depth -= 1
            if depth == 0:
                return k
    return len(code)


# ---------------------------------------------------------------------------------------------
# The module tree.

class Module:
    def __init__(self, path, file):
        self.path = path            # tuple of names, () for the crate root
        self.file = file
        self.children = set()       # child module names (files and inline)
        self.imports = {}           # name -> (lexical module path, full use path as a list)
        self.uses = []              # (lexical module path, path list, file, line, is_doc)


def discover(src):
    """Module paths and files of the crate in `src`; returns (root file, {path: file})."""
    root = None
    for name in ("lib.rs", "main.rs"):
        if os.path.isfile(os.path.join(src, name)):
            root = os.path.join(src, name)
            break
    if root is None:
        raise SystemExit(f"{src}: no lib.rs or main.rs")
    files = {(): root}
    for dirpath, dirnames, filenames in os.walk(src):
        rel = os.path.relpath(dirpath, src)
        parts = () if rel == "." else tuple(rel.split(os.sep))
        if parts[:1] == ("bin",):
            dirnames[:] = []
            continue
        dirnames.sort()
        for f in sorted(filenames):
            if not f.endswith(".rs"):
                continue
            full = os.path.join(dirpath, f)
            if parts == () and f in ("lib.rs", "main.rs"):
                continue
            if f == "mod.rs":
                files[parts] = full
            else:
                files[parts + (f[:-3],)] = full
    return root, files


def node_of(path):
    """The module a lexical path counts as: `tests` modules are part of their parent."""
    path = list(path)
    while path and path[-1] == "tests":
        path.pop()
    return tuple(path)


def use_trees(stmt):
    """Flattens the use tree `stmt` (text between `use` and `;`) into lists of segments; a glob
    ends in `*`, `{self}` names the prefix itself; `as` aliases give (segments, alias)."""
    toks = re.findall(rf"{IDENT}|::|\{{|\}}|,|\*", stmt)
    out = []

    def parse(pos, prefix):
        segs = list(prefix)
        while pos < len(toks):
            t = toks[pos]
            if t == "::":
                pos += 1
            elif t == "{":
                pos += 1
                while pos < len(toks) and toks[pos] != "}":
                    pos = parse(pos, segs)
                    if pos < len(toks) and toks[pos] == ",":
                        pos += 1
                return pos + 1
            elif t in (",", "}"):
                break
            elif t == "*":
                out.append((segs + ["*"], None))
                return pos + 1
            elif t == "as":
                alias = toks[pos + 1] if pos + 1 < len(toks) else None
                out.append((segs, alias))
                return pos + 2
            else:
                segs.append(t)
                pos += 1
                if pos >= len(toks) or toks[pos] in (",", "}"):
                    if segs and segs[-1] == "self":
                        out.append((segs[:-1], segs[-2] if len(segs) > 1 else None))
                    else:
                        out.append((segs, None))
                    return pos
        if segs and segs != list(prefix):
            out.append((segs, None))
        return pos

    pos = 0
    while pos < len(toks):
        pos = parse(pos, [])
        if pos < len(toks) and toks[pos] == ",":
            pos += 1
    return out


class Crate:
    def __init__(self, src, doc_links=False):
        self.src = src
        self.doc_links = doc_links
        root, files = discover(src)
        self.modules = {}
        for path, f in files.items():
            self.modules[path] = Module(path, f)
        for path in list(self.modules):
            for k in range(len(path)):
                parent = path[:k]
                if parent not in self.modules:
                    self.modules[parent] = Module(parent, None)
                self.modules[parent].children.add(path[k])
        for path, f in files.items():
            self.scan(path, f)

    def module(self, path):
        if path not in self.modules:
            self.modules[path] = Module(path, None)
            if path:
                self.module(path[:-1]).children.add(path[-1])
        return self.modules[path]

    def scan(self, fpath, file):
        with open(file, encoding="utf-8") as fh:
            text = fh.read()
        code, docs = clean(text)
        starts = line_starts(text)
        # Inline modules: spans of `mod name { ... }`.
        spans = []
        for m in re.finditer(rf"\bmod\s+({IDENT})\s*\{{", code):
            open_pos = m.end() - 1
            spans.append((m.start(), matching_brace(code, open_pos), m.group(1)))
        spans.sort()

        def lexical(pos):
            path = list(fpath)
            for a, b, name in spans:
                if a <= pos <= b:
                    path.append(name)
            return tuple(path)

        for a, _b, name in spans:
            self.module(lexical(a) + (name,))

        rel = os.path.relpath(file)
        # `use` statements.
        use_spans = []
        for m in re.finditer(r"\buse\b", code):
            end = code.find(";", m.end())
            if end < 0:
                continue
            stmt = code[m.end():end]
            if "{" in stmt and stmt.count("{") != stmt.count("}"):
                continue
            use_spans.append((m.start(), end))
            here = lexical(m.start())
            mod = self.module(here)
            # `pub use` / `pub(crate) use` re-exports a name: followed through, not an edge.
            reexport = re.search(r"\bpub\s*(\([^)]*\))?\s*$", code[max(0, m.start() - 40):m.start()])
            for segs, alias in use_trees(stmt):
                if not segs:
                    continue
                if not reexport:
                    mod.uses.append((here, segs, rel, line_of(starts, m.start()), False))
                if segs[-1] != "*":
                    mod.imports[alias or segs[-1]] = (here, segs)

        def in_use(pos):
            return any(a <= pos <= b for a, b in use_spans)

        path_re = re.compile(rf"(?<![A-Za-z0-9_:])((?:{IDENT}\s*::\s*)+{IDENT})")
        for source, is_doc in ((code, False), (docs, True)):
            if is_doc and not self.doc_links:
                continue
            for m in path_re.finditer(source):
                if not is_doc and in_use(m.start()):
                    continue
                segs = [s.strip() for s in m.group(1).split("::")]
                here = lexical(m.start())
                if segs[0] in KEYWORDS and segs[0] not in ("crate", "self", "super"):
                    continue
                self.module(here).uses.append((here, segs, rel, line_of(starts, m.start()), is_doc))

    # -----------------------------------------------------------------------------------------
    # Resolution.

    def resolve(self, here, segs, depth=0):
        """The module path a path names from lexical module `here`, or None (not this crate)."""
        if depth > 16 or not segs:
            return None
        segs = list(segs)
        if segs[0] == "crate":
            base, rest = (), segs[1:]
        elif segs[0] in ("self", "super"):
            base = list(here)
            k = 0
            if segs[0] == "self":
                k = 1
            while k < len(segs) and segs[k] == "super":
                if not base:
                    return None
                base.pop()
                k += 1
            base, rest = tuple(base), segs[k:]
        elif segs[0] in self.module(here).children:
            base, rest = tuple(here), segs
        elif segs[0] in self.module(here).imports and depth == 0:
            # `name::x` where `name` was imported: the import itself is an edge already.
            return None
        else:
            return None
        cur = base
        while rest and rest[0] in self.module(cur).children:
            cur = cur + (rest[0],)
            rest = rest[1:]
        if rest and rest[0] not in ("*",):
            imp = self.module(cur).imports.get(rest[0])
            if imp is not None:
                target = self.resolve(imp[0], imp[1], depth + 1)
                if target is not None:
                    return target
        return cur

    def edges(self):
        """{(from node, to node): [(file, line, path text, is_doc)]}."""
        out = defaultdict(list)
        for mod in list(self.modules.values()):
            for here, segs, file, line, is_doc in mod.uses:
                target = self.resolve(here, segs)
                if target is None:
                    continue
                a, b = node_of(here), node_of(target)
                if is_doc and related(a, b):
                    continue  # a parent's docs naming its children, a child linking its parent
                if a != b:
                    out[(a, b)].append((file, line, "::".join(segs), is_doc))
        return out

    def nodes(self):
        return sorted({node_of(p) for p in self.modules})


# ---------------------------------------------------------------------------------------------
# Cycles.

def name(path):
    return "::".join(("crate",) + tuple(path))


def related(a, b):
    """Whether one of the two is an ancestor of (or equal to) the other."""
    k = min(len(a), len(b))
    return a[:k] == b[:k]


def sccs(nodes, adj):
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        work = [(v, iter(sorted(adj[v])))]
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        while work:
            u, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(adj[w]))))
                    advanced = True
                    break
                elif w in on:
                    low[u] = min(low[u], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[u])
            if low[u] == index[u]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == u:
                        break
                out.append(sorted(comp))

    for v in nodes:
        if v not in index:
            visit(v)
    return out


def shortest(adj, a, b, allowed):
    prev, q = {a: None}, deque([a])
    while q:
        u = q.popleft()
        if u == b:
            break
        for w in sorted(adj[u]):
            if w in allowed and w not in prev:
                prev[w] = u
                q.append(w)
    if b not in prev:
        return None
    path = [b]
    while path[-1] != a:
        path.append(prev[path[-1]])
    return path[::-1]


def find_cycles(nodes, edges, need_unrelated=True):
    adj = defaultdict(set)
    for a, b in edges:
        adj[a].add(b)
    cycles = []
    for comp in sccs(nodes, adj):
        if len(comp) < 2:
            continue
        members = set(comp)
        pair = next(((x, y) for x in comp for y in comp
                     if x < y and (not need_unrelated or not related(x, y))), None)
        if pair is None:
            continue
        x, y = pair
        there, back = shortest(adj, x, y, members), shortest(adj, y, x, members)
        cycles.append((comp, there + back[1:]))
    return cycles


def lifted(edges):
    out = defaultdict(list)
    for (a, b), ev in edges.items():
        if related(a, b):
            continue
        k = 0
        while a[k] == b[k]:
            k += 1
        out[(a[:k + 1], b[:k + 1])].extend((a, b, e) for e in ev)
    return out


def report(crate, args):
    edges = crate.edges()
    nodes = crate.nodes()
    print(f"{crate.src}: {len(nodes)} modules, {len(edges)} edges")
    if args.edges:
        for (a, b) in sorted(edges):
            print(f"  {name(a)} -> {name(b)}")
    failed = False
    for comp, cycle in find_cycles(nodes, edges):
        failed = True
        print(f"  CYCLE between modules: {' -> '.join(name(p) for p in cycle)}")
        print(f"    (strongly connected: {', '.join(name(p) for p in comp)})")
        for a, b in zip(cycle, cycle[1:]):
            file, line, text, is_doc = edges[(a, b)][0]
            more = len(edges[(a, b)]) - 1
            print(f"    {name(a)} -> {name(b)}: {file}:{line} `{text}`"
                  + (" (doc link)" if is_doc else "") + (f" (+{more} more)" if more else ""))
    if args.folders:
        up = lifted(edges)
        for comp, cycle in find_cycles(sorted({p for e in up for p in e}), up, need_unrelated=False):
            failed = True
            print(f"  CYCLE between folders: {' -> '.join(name(p) for p in cycle)}")
            for a, b in zip(cycle, cycle[1:]):
                src, dst, (file, line, text, is_doc) = up[(a, b)][0]
                more = len(up[(a, b)]) - 1
                print(f"    {name(a)} -> {name(b)} as {name(src)} -> {name(dst)}: {file}:{line} `{text}`"
                      + (" (doc link)" if is_doc else "") + (f" (+{more} more)" if more else ""))
    if not failed:
        print("  no cycle" + (" (modules and folders)" if args.folders else ""))
    return failed


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="See the header of this file for what counts as an edge and a cycle.")
    ap.add_argument("src", nargs="+", help="a crate's src folder (or the crate folder)")
    ap.add_argument("--edges", action="store_true", help="print every edge")
    ap.add_argument("--folders", action="store_true", help="also check folders as units")
    ap.add_argument("--doc-links", action="store_true", help="count paths in doc comments as edges")
    args = ap.parse_args()
    failed = False
    for src in args.src:
        if os.path.isdir(os.path.join(src, "src")) and not os.path.isfile(os.path.join(src, "lib.rs")):
            src = os.path.join(src, "src")
        if not os.path.isdir(src):
            print(f"{src}: not a folder", file=sys.stderr)
            return 2
        failed |= report(Crate(os.path.normpath(src), doc_links=args.doc_links), args)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
