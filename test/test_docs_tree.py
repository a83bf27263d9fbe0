"""The docs describe the repository as it is: docs/architecture.md's tree lists every package, module,
config and doc file (and nothing that is gone), no Markdown file points outside the repository, and the
docs read as reference, not as a diary.

The tree's format (the fenced block under ``## Tree`` in docs/architecture.md): one entry a line,
``<indent><name>  <description>``; the indent is two spaces a level, a name ending in ``/`` is a
directory and the lines indented under it are its entries; a top-level name is relative to the
repository's root. ``__init__.py`` is not listed: its package's directory line stands for it.
"""
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ARCHITECTURE = os.path.join(ROOT, "docs", "architecture.md")

#: the directories the tree lists completely, with the files it must name in them (and in their
#: subdirectories); other names of the tree (package.xml, test/, ...) need only exist.
LISTED = {
    "twin_runtime": (".py",),
    "twin_numerics": (".py",),
    "twin_spec": (".py",),
    "aeromovel_twin": (".py",),
    "antistall_twin": (".py",),
    "benchmarks": (".py",),
    "launch": (".py",),
    "config": (".yaml",),
    "docs": (".md",),
}
SKIP_DIRS = {"__pycache__"}
SKIP_FILES = {"__init__.py"}


def tree_block(text):
    """The lines of the first fenced block after the ``## Tree`` heading."""
    m = re.search(r"^## Tree[ \t]*\n(.*?)^```[^\n]*\n(.*?)^```", text, re.M | re.S)
    assert m, "docs/architecture.md has no fenced block under a '## Tree' heading"
    return m.group(2).splitlines()


def tree_paths(lines):
    """The repository paths the tree names (directories with a trailing '/'), and format errors."""
    paths, errors, stack = [], [], []          # stack: the directory of each open level
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip(" "))
        level, odd = divmod(indent, 2)
        name = line.split()[0]
        if odd or level > len(stack):
            errors.append(f"tree line {n} {line.strip()!r}: indent {indent} spaces; "
                          f"an entry is indented 2 spaces more than its directory's line")
            continue
        del stack[level:]
        path = "".join(stack) + name
        paths.append(path)
        if name.endswith("/"):
            stack.append(name)
    return paths, errors


def repository_paths():
    """What the tree must name: every package and every directory under LISTED's roots that holds a
    listed kind of file, and every such file (no ``__init__.py``). Other directories under the
    roots (docs/img/) may be named."""
    want = set()
    for top, suffixes in LISTED.items():
        for dirpath, dirnames, filenames in os.walk(os.path.join(ROOT, top)):
            dirnames[:] = sorted(d for d in dirnames if d not in SKIP_DIRS and not d.startswith("."))
            rel = os.path.relpath(dirpath, ROOT).replace(os.sep, "/") + "/"
            files = [f for f in filenames if f.endswith(suffixes) and f not in SKIP_FILES]
            has_package = "__init__.py" in filenames
            if files or has_package or rel == top + "/":
                want.add(rel)
            want.update(rel + f for f in files)
    return want


def exists(path):
    full = os.path.join(ROOT, *path.rstrip("/").split("/"))
    return os.path.isdir(full) if path.endswith("/") else os.path.isfile(full)


def test_architecture_tree_names_every_package_module_config_and_doc_and_nothing_else():
    with open(ARCHITECTURE, encoding="utf-8") as f:
        paths, errors = tree_paths(tree_block(f.read()))
    assert not errors, "\n".join(errors)
    named = set(paths)
    dupes = sorted({p for p in paths if paths.count(p) > 1})
    listed_roots = tuple(top + "/" for top in LISTED)
    missing = sorted(repository_paths() - named)
    gone = sorted(p for p in named if not exists(p))
    extra = sorted(p for p in named if p.startswith(listed_roots) and exists(p)
                   and not p.endswith("/") and p not in repository_paths())
    problems = []
    if missing:
        problems.append("add (one line each, indented under its directory's line):\n  "
                        + "\n  ".join(missing))
    if gone or extra:
        problems.append("remove (not in the repository, or not a kind of file the tree lists):\n  "
                        + "\n  ".join(gone + extra))
    if dupes:
        problems.append("named twice:\n  " + "\n  ".join(dupes))
    assert not problems, ("docs/architecture.md, '## Tree' does not match the repository; "
                          + "\n".join(problems))


def test_tree_parser_reads_nesting_and_reports_a_bad_indent():
    lines = ["pkg/         the package", "  a.py       a module", "  sub/", "    b.py",
             "  c.py", "top.txt", "      deep.py"]
    paths, errors = tree_paths(lines)
    assert paths == ["pkg/", "pkg/a.py", "pkg/sub/", "pkg/sub/b.py", "pkg/c.py", "top.txt"]
    assert len(errors) == 1 and "deep.py" in errors[0] and "line 7" in errors[0]


# --- no path outside the repository -------------------------------------------------------------

SKIP_WALK = {"mutants", "build", "install", "log", "node_modules"}


def markdown_files():
    out = []
    for dirpath, dirnames, filenames in os.walk(ROOT):
        dirnames[:] = [d for d in dirnames if not d.startswith(".") and d not in SKIP_WALK
                       and not d.endswith(".egg-info") and d not in SKIP_DIRS]
        out += [os.path.join(dirpath, f) for f in filenames if f.endswith(".md")]
    return sorted(out)


UP = re.compile(r"(?<![\w.~/])\.\./[\w./-]*")
LINK = re.compile(r"\]\(([^)\s]+)\)")
MD_NAME = re.compile(r"(?<![\w/.-])([\w./-]*\w\.md)\b")
MACHINE = re.compile(r"(?<![\w.])/work/[\w./-]*")
URL = re.compile(r"[a-z][a-z0-9+.-]*://[^\s)>`]*")


#: paths outside the repository that are no documents but a user's install source, named where
#: the README tells how to install: the ROS 2 Jazzy build these machines carry beside a clone
#: (what `.ci/run`'s Jazzy stage installs), in the README's ROS section only
INSTALL_SOURCES = {"README.md": re.compile(r"^\.\./shared/ros2(/install\.sh|/activate)?$")}


def outside_references(path, text):
    """Every path ``text`` (the Markdown file ``path``) names that is not a file of the repository
    (an install source of ``INSTALL_SOURCES`` aside)."""
    here = os.path.dirname(path)
    md_names = {os.path.basename(p) for p in markdown_files()}
    bad = []

    def inside(target):
        full = os.path.normpath(os.path.join(here, target))
        return full == ROOT or full.startswith(ROOT + os.sep), full

    for m in LINK.finditer(text):
        target = m.group(1).split("#")[0]
        if not target or re.match(r"[a-z]+:", target):
            continue                       # an anchor, or a URL (http:, mailto:)
        ok, full = inside(target)
        if not ok or not os.path.exists(full):
            bad.append(m.group(1))
    text = URL.sub(" ", text)              # a URL's path is not a path of this repository
    for m in UP.finditer(text):           # '../x': a file of the repository seen from this one
        ok, full = inside(m.group(0).rstrip("."))
        if not ok or not os.path.exists(full):
            bad.append(m.group(0))
    for m in MD_NAME.finditer(text):
        name = m.group(1)
        if name.startswith("../"):
            continue                       # judged above
        if not (os.path.isfile(os.path.join(ROOT, name)) or os.path.isfile(os.path.join(here, name))
                or ("/" not in name and name in md_names)):
            bad.append(name)
    bad += [m.group(0) for m in MACHINE.finditer(text)]
    allowed = INSTALL_SOURCES.get(os.path.relpath(path, ROOT))
    return sorted({b for b in bad if allowed is None or not allowed.match(b)})


@pytest.mark.parametrize("path", markdown_files(), ids=lambda p: os.path.relpath(p, ROOT))
def test_markdown_names_no_path_outside_the_repository(path):
    with open(path, encoding="utf-8") as f:
        bad = outside_references(path, f.read())
    assert not bad, (f"{os.path.relpath(path, ROOT)} names paths outside the repository (bring what "
                     f"the reader needs into the docs instead): {', '.join(bad)}")


def test_outside_reference_check_catches_each_kind(tmp_path):
    doc = os.path.join(ROOT, "docs", "architecture.md")
    text = ("see `../shared/DESIGN.md` and contract7.md, [a](../../x.md), [b](img/none.png), "
            "/work/shared/ros2; fine: docs/testing.md, [c](../README.md), [d](#tree), "
            "[e](https://example.org/a.md), model-notes.md")
    assert outside_references(doc, text) == sorted(
        {"../shared/DESIGN.md", "contract7.md", "../../x.md", "img/none.png", "/work/shared/ros2"})


# --- reference, not diary ----------------------------------------------------------------------

DIARY = re.compile(r"[Ss]ession [0-9]+|[0-9]{2}:[0-9]{2}(-[0-9]{2}:[0-9]{2})? UTC")


def docs_pages():
    d = os.path.join(ROOT, "docs")
    return sorted(os.path.join(d, f) for f in os.listdir(d) if f.endswith(".md"))


@pytest.mark.parametrize("path", docs_pages(), ids=os.path.basename)
def test_docs_read_as_reference_not_a_diary(path):
    with open(path, encoding="utf-8") as f:
        text = f.read()
    # a program's output quoted in a code span (an importer's note naming an epoch) is not prose;
    # a span may wrap over lines: it is blanked, its line breaks kept for the line numbers
    text = re.sub(r"`[^`]*`", lambda m: "\n" * m.group(0).count("\n"), text)
    hits = [(n, m.group(0)) for n, line in enumerate(text.split("\n"), 1)
            for m in DIARY.finditer(line)]
    assert not hits, (f"{os.path.relpath(path, ROOT)} reads as a diary (history belongs in git): "
                      + "; ".join(f"line {n}: {s!r}" for n, s in hits[:12])
                      + (f" (and {len(hits) - 12} more)" if len(hits) > 12 else ""))
