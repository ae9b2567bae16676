"""The repository stands alone: code and docs cite docs/estimator.md (by a
section that exists), never notes or paths outside the checkout."""

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
THIS = pathlib.Path(__file__).resolve()


def _texts():
    for folder, pattern in (("mavekf", "*.py"), ("sitl", "*.py"), ("tests", "*.py"), ("tools", "*.py"), ("docs", "*.md")):
        for path in sorted((ROOT / folder).rglob(pattern)):
            if path.resolve() != THIS:
                yield path, path.read_text(encoding="utf-8")
    yield ROOT / "README.md", (ROOT / "README.md").read_text(encoding="utf-8")


def _sections():
    text = (ROOT / "docs" / "estimator.md").read_text(encoding="utf-8")
    return {int(n) for n in re.findall(r"^## (\d+)\. ", text, re.M)}


def test_every_estimator_md_citation_names_an_existing_section():
    sections = _sections()
    assert len(sections) >= 10
    bad = []
    for path, text in _texts():
        for a, b in re.findall(r"estimator\.md §(\d+)(?:-(\d+))?", text):
            for n in (a, b):
                if n and int(n) not in sections:
                    bad.append(f"{path.relative_to(ROOT)}: §{n}")
    assert bad == []


def test_nothing_cites_notes_or_a_path_outside_the_repository():
    bad = [str(path.relative_to(ROOT)) for path, text in _texts()
           if re.search(r"NOTES(\.md)?\b|/work/|shared/paper", text)]
    assert bad == []
