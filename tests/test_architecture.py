"""The import rules of docs/architecture.md, read from the sources: which part may include or
import which. C includes are parsed from ``#include`` lines, Python imports with ast (imports
inside functions count: a lazy import is still a dependency)."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

import tsactl

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "host" / "tsactl"
INCLUDE = re.compile(r'^\s*#\s*include\s*([<"])([^>"]+)[>"]', re.M)

#: sub-package -> the tsactl sub-packages it may import (besides itself); docs/architecture.md
ALLOWED_IMPORTS: dict[str, set[str]] = {
    "native": set(),
    "runs": set(),
    "models": {"native"},
    "simboard": {"native"},
    "device": {"native", "runs", "models"},
    "studies": {"native", "models", "simboard"},
    "experiments": {"native", "runs", "models", "device", "studies"},
    "commands": {"native", "runs", "models", "device", "studies", "experiments", "simboard", "commands", ""},
}
SUBPACKAGES = set(ALLOWED_IMPORTS)


def _c_files(*dirs: Path) -> list[Path]:
    return sorted(p for d in dirs for p in d.rglob("*") if p.suffix in {".c", ".h", ".inc", ".cpp"})


def _includes(path: Path) -> list[tuple[str, str]]:
    """(delimiter, name) of every #include line."""
    return INCLUDE.findall(path.read_text(errors="replace"))


def _inside(path: Path, folder: Path) -> bool:
    return path.resolve().is_relative_to(folder.resolve())


def _resolve(name: str, search: list[Path]) -> Path | None:
    for d in search:
        if (d / name).is_file():
            return d / name
    return None


# ---------------------------------------------------------------------------------------------- C


def test_shared_includes_nothing_outside_shared():
    shared = ROOT / "shared"
    repo_dirs = [ROOT / "firmware" / "include", ROOT / "firmware" / "src", ROOT / "host" / "sim", PACKAGE]
    files = _c_files(shared)
    assert len(files) > 10
    bad = []
    for f in files:
        for delim, name in _includes(f):
            found = _resolve(name, [f.parent, shared / "include"])
            if found is not None:
                if not _inside(found, shared):
                    bad.append(f"{f.relative_to(ROOT)}: {name} -> {found.relative_to(ROOT)}")
            elif delim == '"' or _resolve(name, repo_dirs) is not None or ".." in name:
                bad.append(f"{f.relative_to(ROOT)}: {name} is not a shared/ header")
    assert not bad, "shared/ must include only its own headers and the C library:\n" + "\n".join(bad)


def test_host_never_includes_firmware_sources():
    firmware_headers = {p.name for p in (ROOT / "firmware").rglob("*.h")}
    files = _c_files(ROOT / "host")
    assert any(f.parent.name == "ffi_glue" for f in files) and any(f.parent.name == "sim" for f in files)
    bad = []
    for f in files:
        for _, name in _includes(f):
            # the harness's include path: its own folder, host/sim, shared/include, libsimavr's headers
            found = _resolve(name, [f.parent, ROOT / "host" / "sim", ROOT / "shared" / "include"])
            if "firmware" in name or (found is not None and _inside(found, ROOT / "firmware")):
                bad.append(f"{f.relative_to(ROOT)}: {name}")
            elif found is None and Path(name).name in firmware_headers:
                bad.append(f"{f.relative_to(ROOT)}: {name} (a firmware header)")
    # nor through the compiler's include path (simulator) or the cffi build's sources
    for mk in ("sim.mk", "telem.mk"):
        flags = re.findall(r"-I\s*(\S+)", (ROOT / "mk" / mk).read_text())
        bad += [f"mk/{mk}: -I{d}" for d in flags if "firmware" in d]
    # nor through the Python side: no path in the package names the firmware's sources
    bad += [f"{where}: {text!r}" for where, text in _package_strings() if re.search(r"firmware[/\\](src|include)", text)]
    assert not bad, "the host touches the firmware only through its built ELF:\n" + "\n".join(bad)


def test_firmware_includes_no_host_code():
    bad = [f"{f.relative_to(ROOT)}: {name}" for f in _c_files(ROOT / "firmware") for _, name in _includes(f)
           if "host/" in name or "tsactl" in name or "sim/" in name]
    assert not bad, "\n".join(bad)


# ---------------------------------------------------------------------------------------------- Python


def _modules() -> list[Path]:
    files = sorted(PACKAGE.rglob("*.py"))
    assert len(files) > 40
    return files


def _subpackage(path: Path) -> str:
    """The sub-package a file of the package belongs to ('' for the top-level modules)."""
    parts = path.relative_to(PACKAGE).parts
    return parts[0] if len(parts) > 1 else ""


def _imported(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, dotted module) of every import; ``from tsactl import x`` names tsactl.x."""
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "tsactl":
                out += [(node.lineno, f"tsactl.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, node.module))
    return out


def _target(module: str) -> str | None:
    """The tsactl sub-package an imported module lives in, '' for tsactl itself, None outside tsactl."""
    parts = module.split(".")
    if parts[0] != "tsactl":
        return None
    return parts[1] if len(parts) > 1 and parts[1] in SUBPACKAGES else ""


def test_subpackages_import_in_the_documented_direction():
    bad = []
    seen: dict[str, set[str]] = {}
    for f in _modules():
        own = _subpackage(f)
        for line, module in _imported(ast.parse(f.read_text())):
            if module.split(".")[0] in {"bench", "tests", "fwutil", "fakes"}:
                bad.append(f"{f.relative_to(PACKAGE)}:{line}: imports {module} (outside the installed package)")
                continue
            target = _target(module)
            if target is None or target == own or own == "":
                continue
            seen.setdefault(own, set()).add(target)
            if target not in ALLOWED_IMPORTS[own]:
                bad.append(f"{f.relative_to(PACKAGE)}:{line}: {own}/ imports {module}")
    assert not bad, "imports against docs/architecture.md:\n" + "\n".join(bad)
    # the rules are not vacuous: the layers below are in use
    assert {"native", "runs", "models"} <= seen["device"] and "device" in seen["experiments"]


def _docstring_nodes(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                ids.add(id(first.value))
    return ids


PATH_INTO = re.compile(r"(^|[/\\])(tests|bench)([/\\]|$)")


def _strings(tree: ast.AST) -> list[ast.Constant]:
    """The string constants of a module that are not docstrings (f-string parts included)."""
    docs = _docstring_nodes(tree)
    return [n for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs]


def _package_strings() -> list[tuple[str, str]]:
    return [(f"{f.relative_to(PACKAGE)}:{n.lineno}", n.value) for f in _modules() for n in _strings(ast.parse(f.read_text()))]


def test_installed_package_never_reads_tests_or_bench():
    bad = [f"{where}: {text!r}" for where, text in _package_strings() if PATH_INTO.search(text)]
    for f in _c_files(PACKAGE):
        bad += [f"{f.relative_to(PACKAGE)}: #include {name}" for _, name in _includes(f) if PATH_INTO.search(name)]
    assert not bad, "the installed package names a path into tests/ or bench/:\n" + "\n".join(bad)


def test_the_rule_catches_a_path_into_tests():
    tree = ast.parse('"""Reads tests/c/x.c (a docstring: allowed)."""\nSRC = ROOT / "tests" / "c"\nP = "bench/c/y.c"\n'
                     'Q = "latest/x"\n')
    hits = sorted(n.value for n in _strings(tree) if PATH_INTO.search(n.value))
    assert hits == ["bench/c/y.c", "tests"]


# ---------------------------------------------------------------------------------------------- public API


def test_public_names_resolve_to_their_defining_modules():
    names = set(tsactl.__all__) - {"__version__"}
    assert {"Board", "SimulatedBoard", "Trajectory", "PreisachOperator", "TcsSession"} <= names
    for name in sorted(names):
        module = importlib.import_module(tsactl._EXPORTS[name])
        assert getattr(tsactl, name) is getattr(module, name), name
        assert module.__name__.split(".")[1] in SUBPACKAGES, name


def test_unknown_public_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no_such_name"):
        tsactl.no_such_name  # noqa: B018


# ---------------------------------------------------------------------------------------------- the map


def _map_blocks() -> str:
    """The code blocks of docs/architecture.md's map (the folder trees)."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    return "\n".join(re.findall(r"```\n(.*?)```", text, re.S))


def test_the_map_names_every_module_of_the_package_and_firmware():
    words = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", _map_blocks()))
    # commands/ holds one module per CLI command (cli.COMMAND_MODULES lists them), named by the map as such
    missing = [str(f.relative_to(ROOT)) for f in _modules()
               if f.stem not in {"__init__", "__main__"} and _subpackage(f) != "commands" and f.stem not in words]
    missing += [str(f.relative_to(ROOT)) for f in sorted((ROOT / "firmware" / "src").glob("*.cpp"))
                if f.stem not in words]
    missing += [f"host/tsactl/{d.name}/" for d in sorted(PACKAGE.iterdir())
                if d.is_dir() and (d / "__init__.py").is_file() and d.name not in words]
    assert not missing, "docs/architecture.md's map does not name:\n" + "\n".join(missing)
