"""Comments and docs say what the code does, in the present tense (docs/architecture.md): no
development log in the tree. The history (issue and session numbers, what a value used to be,
earlier versions) belongs in the commit messages and docs/protocol.md "Versions"."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = ("firmware", "shared", "host", "bench", "tests", "docs", "params", "mk", "scripts")
HISTORY = re.compile(r"\b[Ii]ssue #?\d+\b|\b[Ss]ession \d+\b|\bused to be\b|\bpreviously\b"
                     r"|\bformerly\b|\bearlier versions?\b|\b(?:was|were) \d[\d,.]* ?(?:B|bytes|cycles|ms|us)\b")
#: in the docs also a diary's words (in code "session" is an experiment's or the link's)
DOC_HISTORY = re.compile(r"\b(?:this|last|next) session\b|\bnot started\b|\b20\d\d-\d\d-\d\d \d\d:\d\d\b")
TEXT_SUFFIXES = {".c", ".h", ".cpp", ".inc", ".py", ".md", ".toml", ".mk", ".sh", ".txt", ".ini"}


def _tracked_text_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files", *FOLDERS], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [ROOT / name for name in out.split() if Path(name).suffix in TEXT_SUFFIXES and (ROOT / name).is_file()]


def _hits(text: str, doc: bool = False) -> list[str]:
    return [m.group(0) for pattern in ((HISTORY, DOC_HISTORY) if doc else (HISTORY,)) for m in pattern.finditer(text)]


def test_no_development_log_in_comments_and_docs() -> None:
    files = _tracked_text_files()
    assert len(files) > 200
    me = Path(__file__).resolve()
    bad = [f"{f.relative_to(ROOT)}:{n}: {line.strip()[:100]}" for f in files if f.resolve() != me
           for n, line in enumerate(f.read_text(errors="replace").splitlines(), 1) if _hits(line, f.suffix == ".md")]
    assert not bad, "history in the tree (it goes in the commit message):\n" + "\n".join(bad)


def test_the_pattern_catches_history_and_passes_descriptions() -> None:
    assert _hits("// was 63 B before the split") == ["was 63 B"]
    assert _hits("# issue 15 asks for it") == ["issue 15"]
    assert _hits("the unpaced board of earlier versions") == ["earlier versions"]
    assert _hits("a setpoint beyond the soft limits was clamped") == []
    assert _hits("PING starts a session (reply cache cleared)") == []
    assert _hits("Measured this session: 12 ms", doc=True) == ["this session"]
    assert _hits("click.echo(f'this session: {text}')") == []
