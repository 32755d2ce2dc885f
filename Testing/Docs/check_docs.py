#!/usr/bin/python3
"""check_docs.py [ROOT] [--file PATH LABEL]... [--self-test PATH LABEL]

Keeps the documentation honest; fails (exit 1, one line per problem) when
  - a relative Markdown link in README.md, docs/**/*.md, Examples/**/README.md,
    Testing/**/README.md, Modules/**/README.md or Wrapping/**/README.md points
    to a file or folder that does not exist, or outside the repository;
  - one of those pages, or a source or header under Modules/, Wrapping/,
    Examples/ or Testing/, names a specification that is not in the
    repository (cli-contract.md, or a design.md other than docs/design.md);
  - a source or header names a docs/....md page that does not exist;
  - one of those pages names a path of the development machine (its work
    or temporary folder, MACHINE_PATH below);
  - one of those pages cites a commit hash (7 to 40 hex digits with letters
    and digits) or a machine load ("load 3-18", "at load 7") as evidence:
    a result is stated with its command, not with the binary or the load it
    was measured on.
--file PATH LABEL checks one more Markdown file as if it lay at LABEL (a path
relative to ROOT), e.g. an old version from git. --self-test PATH LABEL checks
only that file and succeeds when every kind of problem above is found in it
(the test of the checker). Standard library only.
"""
import os
import re
import sys

PAGE_GLOBS = (
    ("", ("README.md",)),
    ("docs", None),
    ("Examples", ("README.md",)),
    ("Testing", ("README.md",)),
    ("Modules", ("README.md",)),
    ("Wrapping", ("README.md",)),
)
SOURCE_DIRS = ("Modules", "Wrapping", "Examples", "Testing")
SOURCE_EXTENSIONS = (".h", ".hxx", ".cxx", ".cpp", ".py", ".sh", ".txt", ".cmake", ".wrap")

LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
SPEC_CONTRACT = re.compile(r"cli-contract\.md")
SPEC_DESIGN = re.compile(r"([\w./-]*)design\.md")
MACHINE_PATH = re.compile(r"(?<![\w.~-])/(?:work|tmp)/")
# A hex word of 7-40 digits with at least one letter a-f and two digits.
HEX_WORD = re.compile(r"(?<![#\w./-])([0-9a-f]{7,40})(?![\w-])")
LOAD = re.compile(r"\b(?:at\s+|a\s+)?load(?:\s+average)?\s*(?:of\s+|~\s*|=\s*)?\d+(?:\.\d+)?(?:\s*(?:-|to)\s*\d+(?:\.\d+)?)?\b",
                  re.IGNORECASE)


def markdown_pages(root):
    for top, names in PAGE_GLOBS:
        base = os.path.join(root, top)
        if top == "":
            for n in names:
                p = os.path.join(root, n)
                if os.path.isfile(p):
                    yield n
            continue
        if not os.path.isdir(base):
            continue
        for d, dirs, files in os.walk(base):
            dirs[:] = sorted(x for x in dirs if not x.startswith("."))
            for f in sorted(files):
                if (names is None and f.endswith(".md")) or (names is not None and f in names):
                    yield os.path.relpath(os.path.join(d, f), root)


def source_files(root):
    for top in SOURCE_DIRS:
        base = os.path.join(root, top)
        if not os.path.isdir(base):
            continue
        for d, dirs, files in os.walk(base):
            dirs[:] = sorted(x for x in dirs if not x.startswith("."))
            for f in sorted(files):
                if f.endswith(SOURCE_EXTENSIONS) or f == "CMakeLists.txt":
                    yield os.path.relpath(os.path.join(d, f), root)


def prose_lines(text):
    """(line number, line, in a fenced code block) of a Markdown text."""
    fenced = False
    for n, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            yield n, line, True
            continue
        yield n, line, fenced


def is_commit_like(word):
    letters = sum(c in "abcdef" for c in word)
    digits = sum(c.isdigit() for c in word)
    return letters >= 1 and digits >= 2


def names_repository_design(page_dir, token):
    """Whether `token`design.md, named on a page in page_dir, is docs/design.md."""
    if "shared" in token:
        return False
    if token.endswith("docs/") and not token.startswith("."):
        return True  # "docs/design.md" written out in prose
    return os.path.normpath(os.path.join(page_dir, token + "design.md")) == os.path.join("docs", "design.md")


def check_spec_names(label, n, line, problems, page_dir):
    if SPEC_CONTRACT.search(line):
        problems.append(f"{label}:{n}: names cli-contract.md, a specification that is not in the repository")
    # A link's text is its target's business: drop the links to docs/design.md first.
    def keep(m):
        target = m.group(1).split("#", 1)[0]
        return "" if target.endswith("design.md") and names_repository_design(page_dir, target[:-len("design.md")]) else m.group(0)
    line = LINK.sub(keep, line)
    for m in SPEC_DESIGN.finditer(line):
        token = m.group(1)
        if not names_repository_design(page_dir, token):
            problems.append(f"{label}:{n}: names \"{token}design.md\", which is not the repository's docs/design.md")


def check_page(root, label, text, problems):
    page_dir = os.path.dirname(label)
    for n, line, fenced in prose_lines(text):
        if not fenced:
            for m in LINK.finditer(line):
                target = m.group(1)
                if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target) or target.startswith("#"):
                    continue
                path = target.split("#", 1)[0].split("?", 1)[0]
                if not path:
                    continue
                if path.startswith("/"):
                    problems.append(f"{label}:{n}: absolute link {target}")
                    continue
                resolved = os.path.normpath(os.path.join(root, page_dir, path))
                if os.path.commonpath([resolved, root]) != root:
                    problems.append(f"{label}:{n}: link to {target}, outside the repository")
                elif not os.path.exists(resolved):
                    problems.append(f"{label}:{n}: link to {target}, which does not exist")
        check_spec_names(label, n, line, problems, page_dir)
        if MACHINE_PATH.search(line):
            problems.append(f"{label}:{n}: names a path of the development machine: {line.strip()[:80]}")
        for m in HEX_WORD.finditer(line):
            if is_commit_like(m.group(1)):
                problems.append(f"{label}:{n}: cites what looks like a commit hash ({m.group(1)}); state the command instead")
        for m in LOAD.finditer(line):
            problems.append(f"{label}:{n}: cites a machine load (\"{m.group(0).strip()}\"); state the machine once, not its load")


DOC_PATH = re.compile(r"(?<![\w/.-])(docs/[\w/.-]*\.md)")


def check_source(root, label, text, problems):
    for n, line in enumerate(text.splitlines(), 1):
        for m in DOC_PATH.finditer(line):
            if not os.path.isfile(os.path.join(root, m.group(1))):
                problems.append(f"{label}:{n}: names {m.group(1)}, which does not exist")
        if SPEC_CONTRACT.search(line):
            problems.append(f"{label}:{n}: names cli-contract.md, a specification that is not in the repository")
        for m in SPEC_DESIGN.finditer(line):
            token = m.group(1)
            if "shared" in token or not token.endswith("docs/"):
                problems.append(f"{label}:{n}: names \"{token}design.md\", which is not the repository's docs/design.md")


KINDS = {
    "link": ": link to ",
    "specification": "not in the repository",
    "machine path": "path of the development machine",
    "commit hash": "commit hash",
    "machine load": "machine load",
}


def self_test(root, path, label):
    problems = []
    with open(path, encoding="utf-8") as f:
        # The fixture names a machine folder as MACHINE_DIR (the repository
        # itself holds no such path); the checker must find the real one.
        check_page(root, label, f.read().replace("MACHINE_DIR", "/" + "tmp"), problems)
    missed = [k for k, text in KINDS.items() if not any(text in p for p in problems)]
    for p in problems:
        print(p)
    if missed:
        print(f"check_docs self-test: {path} has a {', '.join(missed)} problem the checker missed")
        return 1
    print(f"check_docs self-test: every kind of problem found in {path} ({len(problems)} problems)")
    return 0


def main(argv):
    args = argv[1:]
    if "--self-test" in args:
        i = args.index("--self-test")
        root = os.path.abspath(args[0] if i > 0 else os.path.join(os.path.dirname(__file__), "..", ".."))
        return self_test(root, args[i + 1], args[i + 2])
    extra = []
    while "--file" in args:
        i = args.index("--file")
        extra.append((args[i + 1], args[i + 2]))
        del args[i:i + 3]
    root = os.path.abspath(args[0] if args else os.path.join(os.path.dirname(__file__), "..", ".."))
    problems = []
    pages = 0
    for label in markdown_pages(root):
        with open(os.path.join(root, label), encoding="utf-8") as f:
            check_page(root, label, f.read(), problems)
        pages += 1
    for path, label in extra:
        with open(path, encoding="utf-8") as f:
            check_page(root, label, f.read(), problems)
        pages += 1
    sources = 0
    for label in source_files(root):
        if os.path.dirname(label) == os.path.relpath(os.path.dirname(os.path.abspath(__file__)), root):
            continue  # the checker and its test data
        try:
            with open(os.path.join(root, label), encoding="utf-8") as f:
                check_source(root, label, f.read(), problems)
        except UnicodeDecodeError:
            continue
        sources += 1
    for p in problems:
        print(p)
    print(f"check_docs: {pages} pages, {sources} sources, {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
