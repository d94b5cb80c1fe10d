"""Every ```python block of README.md and docs/*.md runs as printed, so that an example
can never rot.

Each block runs on its own (a fresh namespace; every block has its imports), in a
temporary working directory, with torch on one thread (as ``uav-tw train`` runs it: two
threads of a small MLP on a loaded 2-core machine are many times slower, and the test
would time the load instead of the example). Two marks, HTML comments on a line of their
own, tell the test more:

- ``<!-- readme-test: output -->`` right after a python block, followed by a ```text
  block: that text is what the block prints; the test compares it line for line.
- ``<!-- readme-test: skip: REASON -->`` right before a python block: the block cannot
  run here (e.g. it needs a cluster); the test reports it as skipped with the reason.

A block that imports torchrl, tensordict, benchmarl or our modules on them is marked
``marl`` (it runs in the venv with the ``marl`` extra, as the other ``marl`` tests).
"""

from __future__ import annotations

import contextlib
import io
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
OUTPUT_MARK = "<!-- readme-test: output -->"
SKIP_MARK = re.compile(r"<!-- readme-test: skip: (.+?) -->")


@dataclass(frozen=True)
class Block:
    """One fenced python block: its file, first line, code, printed output (when shown)
    and the reason it is not run (when marked)."""

    path: Path
    line: int
    code: str
    output: str | None
    skip: str | None

    @property
    def name(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def _fence(lines: list[str], start: int) -> tuple[str, int]:
    """The body of the fenced block whose opening line is ``start``, and the index of
    the line after its closing fence."""
    end = start + 1
    while end < len(lines) and not lines[end].startswith("```"):
        end += 1
    if end == len(lines):
        raise ValueError(f"unclosed code block opened at line {start + 1}")
    return "\n".join(lines[start + 1:end]) + "\n", end + 1


def _next_text(lines: list[str], i: int) -> int:
    while i < len(lines) and not lines[i].strip():
        i += 1
    return i


def blocks_of(path: Path) -> list[Block]:
    """The python blocks of a Markdown file, with their marks."""
    lines = path.read_text().splitlines()
    found = []
    i = 0
    while i < len(lines):
        if not lines[i].startswith("```"):
            i += 1
            continue
        info = lines[i][3:].strip()
        start = i
        body, i = _fence(lines, start)
        if info != "python":
            continue
        before = next((lines[k] for k in range(start - 1, -1, -1) if lines[k].strip()), "")
        skip = SKIP_MARK.fullmatch(before.strip())
        output = None
        k = _next_text(lines, i)
        if k < len(lines) and lines[k].strip() == OUTPUT_MARK:
            k = _next_text(lines, k + 1)
            if k == len(lines) or lines[k].strip() != "```text":
                raise ValueError(f"{path}:{k + 1}: {OUTPUT_MARK} must be followed by a"
                                 " ```text block")
            output, i = _fence(lines, k)
        found.append(Block(path, start + 1, body, output, skip and skip.group(1)))
    return found


DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCKS = [b for doc in DOCS for b in blocks_of(doc)]
# a block that imports TorchRL, BenchMARL or our modules on them needs the marl extra:
# marked ``marl`` like the other tests that do (run in .venv-marl, deselected elsewhere)
MARL = re.compile(r"^\s*(?:from|import)\s+(?:torchrl|benchmarl|tensordict"
                  r"|agents\.training\.(?:torchrl_env|benchmarl_\w+))\b", re.M)


def _param(block: Block):
    return pytest.param(block, marks=pytest.mark.marl) if MARL.search(block.code) else block


def test_the_readme_has_examples_and_the_parser_reads_the_marks(tmp_path):
    assert len([b for b in BLOCKS if b.path.name == "README.md"]) >= 5
    doc = tmp_path / "x.md"
    doc.write_text("text\n\n<!-- readme-test: skip: needs a cluster -->\n```python\n"
                   "import ray\n```\n\n```python\nprint(1)\n```\n\n" + OUTPUT_MARK
                   + "\n```text\n1\n```\n```bash\nls\n```\n")
    one, two = blocks_of(doc)
    assert (one.code, one.skip, one.output) == ("import ray\n", "needs a cluster", None)
    assert (two.code, two.skip, two.output, two.line) == ("print(1)\n", None, "1\n", 8)
    doc.write_text("```python\nprint(1)\n```\n" + OUTPUT_MARK + "\n```bash\n1\n```\n")
    with pytest.raises(ValueError, match="must be followed by a ```text block"):
        blocks_of(doc)


@contextlib.contextmanager
def _one_torch_thread():
    try:
        import torch
    except ImportError:  # the examples that need torch then fail with their own error
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("block", [_param(b) for b in BLOCKS], ids=[b.name for b in BLOCKS])
def test_example_runs_as_printed(block: Block, tmp_path, monkeypatch):
    if block.skip:
        pytest.skip(f"{block.name} is marked not run: {block.skip}")
    monkeypatch.chdir(tmp_path)
    printed = io.StringIO()
    with _one_torch_thread(), contextlib.redirect_stdout(printed):
        exec(compile(block.code, block.name, "exec"), {"__name__": "__readme__"})
    if block.output is not None:
        got = [line.rstrip() for line in printed.getvalue().rstrip("\n").splitlines()]
        want = [line.rstrip() for line in block.output.rstrip("\n").splitlines()]
        assert got == want, f"{block.name} printed other output than the README shows"
