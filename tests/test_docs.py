"""The documentation stays short, current and free of development history (no simulator)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
CHANGELOG = ROOT / "CHANGELOG.md"
#: The user docs whose repository paths must exist (CHANGELOG.md names moved and removed ones).
DOCS = [README, ROOT / "benchmarks" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: Top-level entries of the repository a path in the docs may start with.
REPO_DIRS = ("dual_retrieval_env", "baselines", "agents", "benchmarks", "docs", "examples", "tests", ".ci")
REPO_FILES = ("README.md", "CHANGELOG.md", "LICENSE", "pyproject.toml")
#: Python packages whose dotted names the docs use (``dual_retrieval_env.mmas.schedule``).
PACKAGES = ("dual_retrieval_env", "baselines", "agents", "benchmarks")
#: Directories that are not the project's own text (virtual envs, build and run outputs).
SKIP_DIRS = {"results", "runs", "build", "dist", "node_modules", "__pycache__"}
#: The exact test command of .ci/run, which the README must show.
TEST_COMMAND = 'pip install torch==2.13.0 && pip install -e ".[rl,ray,test]" && pytest'

#: Development history: "session N", "this session", "session's", "sessions", "issue N",
#: "issue #N" (also hyphenated), commit hashes. "Ray session(s)" and "TensorBoard
#: session(s)" are not history.
HISTORY = re.compile(
    r"""
    \bsessions?[\s-]+\#?\d+
    | \bthis\s+session\b
    | (?<!ray\s)(?<!tensorboard\s)\bsession['’]s\b
    | (?<!ray\s)(?<!tensorboard\s)\bsessions\b
    | \bissues?[\s-]*\#\d+
    | \bissues?[\s-]+\d+
    """,
    re.IGNORECASE | re.VERBOSE,
)
#: A commit hash: 7-40 hex digits with at least one digit and one letter.
COMMIT = re.compile(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b")


def _text_files(*suffixes: str) -> list[Path]:
    """The repository's own files with these suffixes (hidden and output directories skipped)."""
    files = []
    for path in ROOT.rglob("*"):
        rel = path.relative_to(ROOT)
        if any(part.startswith(".") or part in SKIP_DIRS or part.endswith(".egg-info") for part in rel.parts[:-1]):
            continue
        if path.is_file() and path.suffix in suffixes:
            files.append(path)
    return sorted(files)


def _history(paths: list[Path], hashes: bool) -> list[str]:
    found = []
    for path in paths:
        if path in (CHANGELOG, Path(__file__).resolve()):
            continue  # the history's own place, and this file's examples of it
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            hits = [m.group(0) for m in HISTORY.finditer(line)]
            if hashes:
                hits += [m.group(0) for m in COMMIT.finditer(line)]
            found += [f"{path.relative_to(ROOT)}:{number}: {hit!r}" for hit in hits]
    return found


def _mentions(path: Path) -> set[tuple[str, bool]]:
    """Candidate paths of a Markdown file: words of code spans and blocks, and link targets.

    Each comes with whether it is a link (resolved from the file's folder) or code
    (resolved from the repository root).
    """
    text = path.read_text(encoding="utf-8")
    code = re.findall(r"```.*?\n(.*?)```", text, flags=re.S)
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    code += re.findall(r"`([^`\n]+)`", prose)
    words = {w.strip("'\",;:()[]") for span in code for w in span.split()}
    links = set(re.findall(r"\]\(([^)\s]+)\)", prose))
    return {(w, False) for w in words} | {(link, True) for link in links}


def _resolve_dotted(name: str) -> bool:
    """Whether ``pkg.module.attr`` names a module of the repository (and ``attr`` appears in it)."""
    parts = name.split(".")
    path = ROOT / parts[0]
    for i, part in enumerate(parts[1:], 1):
        if (path / part).is_dir():
            path = path / part
        elif (path / f"{part}.py").is_file():
            path = path / f"{part}.py"
        else:
            module = path / "__init__.py" if path.is_dir() else path
            # The rest are attributes: the first must be defined or imported in the module.
            return module.is_file() and re.search(rf"\b{re.escape(part)}\b", module.read_text()) is not None
        if path.is_file() and i < len(parts) - 1:
            return re.search(rf"\b{re.escape(parts[i + 1])}\b", path.read_text()) is not None
    return path.exists()


def _subpackages() -> set[str]:
    """Names of the packages' subpackages (``motion``, ``bench``, ...)."""
    return {d.name for package in PACKAGES for d in (ROOT / package).iterdir() if (d / "__init__.py").is_file()}


def _module_files() -> set[str]:
    """File names of the repository's Python files."""
    return {p.name for p in _text_files(".py")}


def _entry_point_groups() -> set[str]:
    """The entry point groups pyproject.toml declares (dotted names that are not modules)."""
    return set(re.findall(r'^\[project\.entry-points\."([^"]+)"\]', (ROOT / "pyproject.toml").read_text(), re.M))


def _link_missing(doc: Path, target: str) -> bool:
    """Whether a link target of ``doc`` is a local file that does not exist."""
    if re.match(r"[a-z]+:", target) or target.startswith("#"):
        return False  # a URL or an anchor
    return not (doc.parent / target.split("#")[0]).exists()


def _code_missing(word: str) -> bool:
    """Whether a word of code names a repository path, file or module that does not exist."""
    word = word.split("::")[0].rstrip(".")
    if any(c in word for c in "*<>{}$|=") or word in _entry_point_groups():
        return False  # a pattern, a placeholder, an option value or an entry point group
    if "/" in word and word.split("/")[0] in REPO_DIRS:
        return not (ROOT / word).exists()
    if "/" in word and word.split("/")[0] in _subpackages():
        # A path inside a package, e.g. motion/separation.py or bench/jobs.py.
        return not any((ROOT / package / word).exists() for package in PACKAGES)
    if word in REPO_FILES:
        return not (ROOT / word).exists()
    if re.fullmatch(r"\w+\.py", word):
        return word not in _module_files()
    if re.fullmatch(r"[A-Za-z_]\w*(\.\w+)+", word) and word.split(".")[0] in PACKAGES:
        return not _resolve_dotted(word)
    return False


def _missing(path: Path) -> list[str]:
    """The repository paths, files and modules ``path`` names that do not exist."""
    return [
        word
        for word, is_link in sorted(_mentions(path))
        if (_link_missing(path, word) if is_link else _code_missing(word))
    ]


def test_readme_is_at_most_200_lines():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines"


def test_readme_shows_the_ci_test_command():
    assert TEST_COMMAND in README.read_text(encoding="utf-8")
    assert TEST_COMMAND in (ROOT / ".ci" / "run").read_text(encoding="utf-8")


def test_license_and_changelog_exist():
    assert "MIT License" in (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert CHANGELOG.read_text(encoding="utf-8").startswith("# Changelog")


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_repository_path_named_in_the_docs_exists(doc):
    assert not _missing(doc), f"{doc.relative_to(ROOT)} names paths that do not exist: {_missing(doc)}"


def test_the_path_check_sees_code_spans_blocks_and_links(tmp_path):
    doc = tmp_path / "d.md"
    doc.write_text(
        "Run `python benchmarks/run.py --quick` or [it](README.md).\n\n"
        "```bash\npython benchmarks/nowhere.py\n```\n`dual_retrieval_env/timing.py`, [x](gone.md), "
        "`dual_retrieval_env.mmas.schedule.Schedule`, `dual_retrieval_env.timing.pick_conflict`, "
        "`motion/separation.py`, `motion/clearances.py`, `time_model.py`, `timeparam.py`\n"
    )
    mentions = {w for w, _ in _mentions(doc)}
    assert {"benchmarks/run.py", "benchmarks/nowhere.py", "README.md", "gone.md"} <= mentions
    assert set(_missing(doc)) == {
        "benchmarks/nowhere.py",
        "dual_retrieval_env/timing.py",
        "gone.md",
        "README.md",  # a link resolves from the file's folder
        "dual_retrieval_env.timing.pick_conflict",
        "motion/clearances.py",
        "timeparam.py",
    }


@pytest.mark.parametrize(
    "text, history",
    [
        ("measured in session 6", True),
        ("Session-8 targets", True),
        ("in this session", True),
        ("the session's figures", True),
        ("over two sessions", True),
        ("issue 12's target", True),
        ("see issue #2", True),
        ("the issue-12 target", True),
        ("a caller's own Ray session is reused", False),
        ("TensorBoard sessions and Ray sessions", False),
        ("the Ray session's address", False),
        ("an issue with the mask", False),
    ],
)
def test_the_history_pattern(text, history):
    assert bool(HISTORY.search(text)) is history


def test_no_history_in_docs_and_configs():
    """No development history outside CHANGELOG.md in Markdown and TOML files."""
    found = _history(_text_files(".md", ".toml"), hashes=True)
    assert not found, "history outside CHANGELOG.md:\n" + "\n".join(found)


def test_changelog_names_no_sessions_issues_or_commits():
    text = CHANGELOG.read_text(encoding="utf-8")
    hits = [m.group(0) for m in HISTORY.finditer(text)] + [m.group(0) for m in COMMIT.finditer(text)]
    assert not hits, f"CHANGELOG.md: {hits}"


def test_no_history_in_code():
    """No development history in Python files."""
    found = _history(_text_files(".py"), hashes=False)
    assert not found, "history in code:\n" + "\n".join(found)
