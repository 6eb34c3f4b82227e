"""One build definition: `make firmware` / `make firmware-core` compile exactly the sources and flags of
platformio.ini's envs mega2560 / mega2560_core; RAM budgets of both."""

from __future__ import annotations

import configparser
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
INI = ROOT / "platformio.ini"
ENV = "env:mega2560"
CORE_ENV = "env:mega2560_core"  # TSA_FW_MODELS=0: the base configuration, no model spaces
RAM_BYTES = 8192


def _ini() -> configparser.ConfigParser:
    cp = configparser.ConfigParser(interpolation=None, inline_comment_prefixes=(";",))
    cp.read(INI)
    return cp


def _expand(cp: configparser.ConfigParser, value: str) -> list[str]:
    value = re.sub(r"\$\{(\w+)\.(\w+)\}", lambda m: cp.get(m.group(1), m.group(2)), value)
    return value.split()


def _expected(env: str = ENV) -> dict:
    """Read platformio.ini here, independently of scripts/pio_flags.py."""
    cp = _ini()
    src_dir = ROOT / cp.get("platformio", "src_dir")
    sources = []
    for sign, pattern in re.findall(r"([+-])<([^>]+)>", cp.get(env, "build_src_filter")):
        assert sign == "+"
        sources += sorted(str(p.resolve().relative_to(ROOT)) for p in src_dir.glob(pattern))
    common = _expand(cp, cp.get(env, "build_flags"))
    board = [f"-mmcu={cp.get(env, 'board_build.mcu')}", f"-DF_CPU={cp.get(env, 'board_build.f_cpu')}"]
    return {
        "sources": sources,
        "c": board + common + _expand(cp, cp.get("tsa", "c_flags")),
        "cxx": board + common + _expand(cp, cp.get("tsa", "cxx_flags")),
        "ld": _expand(cp, cp.get("tsa", "link_flags")),
    }


def test_every_firmware_source_is_in_the_build() -> None:
    exp = _expected()
    for cpp in (ROOT / "firmware" / "src").glob("*.cpp"):
        assert str(cpp.relative_to(ROOT)) in exp["sources"]
    for src in exp["sources"]:
        assert (ROOT / src).is_file(), src
    assert "shared/src/frame.c" in exp["sources"] and "shared/src/tsa_kin.c" in exp["sources"]


@pytest.mark.parametrize("env,target", [(ENV, "firmware"), (CORE_ENV, "firmware-core")])
def test_make_compiles_each_source_with_the_platformio_flags(env: str, target: str) -> None:
    exp = _expected(env)
    out = subprocess.run(["make", "-n", "-B", target], cwd=ROOT, capture_output=True, text=True, check=True)
    compiles = {}
    for line in out.stdout.splitlines():
        words = line.split()
        if words and words[0] in ("avr-gcc", "avr-g++") and "-c" in words:
            src = words[words.index("-c") + 1]
            flags = [w for w in words[1:] if w not in ("-MMD", "-MP")]
            flags = flags[: flags.index("-c")]
            compiles[src] = (words[0], flags)
        elif words and words[0] == "avr-g++" and "-o" in words and words[words.index("-o") + 1].endswith(".elf"):
            link = words
    assert sorted(compiles) == sorted(exp["sources"])
    for src, (compiler, flags) in compiles.items():
        want = exp["c"] if src.endswith(".c") else exp["cxx"]
        assert compiler == ("avr-gcc" if src.endswith(".c") else "avr-g++")
        assert flags == want, src
    for flag in exp["ld"]:
        assert flag in link


@pytest.mark.parametrize("env,target", [(ENV, "firmware"), (CORE_ENV, "firmware-core")])
def test_recorded_build_commands_match(env: str, target: str) -> None:
    rec = ROOT / "build" / target / "build_commands.json"
    if not rec.is_file():
        pytest.fail(f"run `make {target}` first")
    data = json.loads(rec.read_text())
    exp = _expected(env)
    assert data["sources"].split() == exp["sources"]
    assert data["cflags"].split() == exp["c"] and data["cxxflags"].split() == exp["cxx"]


def test_core_env_is_the_full_env_without_the_models() -> None:
    cp = _ini()
    for key in ("platform", "board", "board_build.mcu", "board_build.f_cpu", "upload_protocol",
                "upload_speed", "extra_scripts"):
        assert cp.get(CORE_ENV, key) == cp.get(ENV, key), key
    full, core = _expected(ENV), _expected(CORE_ENV)
    assert core["sources"] == full["sources"] and core["ld"] == full["ld"]
    assert "-DTSA_FW_MODELS=0" not in full["cxx"]
    assert [f for f in core["cxx"] if f != "-DTSA_FW_MODELS=0"] == full["cxx"]
    assert [f for f in core["c"] if f != "-DTSA_FW_MODELS=0"] == full["c"]
    assert cp.get("platformio", "default_envs") == "mega2560"


@pytest.mark.parametrize("pioenv", ["mega2560", "mega2560_core"])
def test_platformio_extra_script_appends_the_same_flags(pioenv: str) -> None:
    """Run scripts/pio_flags.py the way PlatformIO's SCons does (Import + env) with a stand-in env."""

    class FakeEnv(dict):
        def Append(self, **kw: list[str]) -> None:  # noqa: N802 - SCons API name
            for k, v in kw.items():
                self.setdefault(k, []).extend(v)

    env = FakeEnv(PIOENV=pioenv, PROJECT_DIR=str(ROOT))
    code = (ROOT / "scripts" / "pio_flags.py").read_text()
    exec(compile(code, "pio_flags.py", "exec"), {"Import": lambda name: None, "env": env, "__name__": "SCons"})
    cp = _ini()
    assert env["CFLAGS"] == _expand(cp, cp.get("tsa", "c_flags"))
    assert env["CXXFLAGS"] == _expand(cp, cp.get("tsa", "cxx_flags"))
    assert env["LINKFLAGS"] == _expand(cp, cp.get("tsa", "link_flags"))


def _build_data_bytes(target: str) -> int:
    """Static RAM (.data + .bss + .noinit) as printed by the build's `avr-size -C`."""
    out = subprocess.run(["make", target], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    m = re.search(r"Data:\s+(\d+) bytes", out)
    assert m and re.search(r"Program:\s+\d+ bytes", out), out
    return int(m.group(1))


def test_core_build_ram_within_60_percent() -> None:
    # The base configuration: four channels, encoders, P loop, link, params/EEPROM, streaming,
    # telemetry, safety in at most 60 % of 8 KiB. That is env mega2560_core (no model spaces).
    assert _build_data_bytes("firmware-core") <= int(0.60 * RAM_BYTES)  # 4915 B


def test_full_build_ram_within_the_models_budget() -> None:
    # The full build adds the model spaces (Preisach L <= 15 + TCS table + shared staging,
    # docs/firmware.md "RAM"): a measured budget for that configuration, not the base one. Its
    # stack margin is checked by tests/test_fw_models.py (DIAG stack high-water). 7,250 B (bench/
    # budgets.toml fw_static_ram) keeps 256 B of stack free at the deepest measured stack, 570 B
    # (the IMU loop at 1 kHz with telemetry every tick), with 46 B to spare.
    assert _build_data_bytes("firmware") <= 7250


def test_core_build_leaves_the_model_storage_out() -> None:
    """The switch really removes the model buffers (not just the flag in the command line)."""
    syms = {}
    for target in ("firmware", "firmware-core"):
        elf = ROOT / "build" / target / "tsa_firmware.elf"
        if not elf.is_file():
            pytest.fail(f"run `make {target}` first")
        out = subprocess.run(["avr-nm", "-C", "-S", str(elf)], capture_output=True, text=True, check=True).stdout
        syms[target] = {line.split(maxsplit=3)[-1] for line in out.splitlines() if len(line.split(maxsplit=3)) == 4}
    model_buffers = {"(anonymous namespace)::staging", "(anonymous namespace)::tcs_fixed",
                     "(anonymous namespace)::hyst_table_bytes"}
    assert model_buffers <= syms["firmware"]
    assert not model_buffers & syms["firmware-core"]


def _platformio_config(tmp_path: Path) -> dict[str, dict]:
    """platformio.ini as PlatformIO itself resolves it (`pio project config --json-output`: offline,
    no platform needed), sections by name. Its own core folder: nothing of the user's is touched."""
    pio = shutil.which("pio", path=str(Path(sys.executable).parent)) or shutil.which("pio")
    if pio is None:
        pytest.skip("PlatformIO is not installed (pip install -e '.[pio]'; `make test` installs it)")
    env = {**os.environ, "PLATFORMIO_CORE_DIR": str(tmp_path / "pio-core"), "PLATFORMIO_SETTING_ENABLE_TELEMETRY": "no",
           "PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL": "9999"}
    out = subprocess.run([pio, "project", "config", "--json-output"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120, env=env, check=True).stdout
    return {section: dict(options) for section, options in json.loads(out)}


@pytest.mark.parametrize("pioenv,target", [("mega2560", "firmware"), ("mega2560_core", "firmware-core")])
def test_platformio_resolves_each_environment_to_the_sources_and_flags_make_builds(tmp_path: Path, pioenv: str,
                                                                                     target: str) -> None:
    """PlatformIO's reading of platformio.ini (not this repository's parser): the sources of
    build_src_filter and the flags it passes (board, build_flags, and the [tsa] flags the extra
    script appends) are what `make` recorded for the same environment."""
    rec = ROOT / "build" / target / "build_commands.json"
    if not rec.is_file():
        pytest.fail(f"run `make {target}` first")
    made = json.loads(rec.read_text())
    cfg = _platformio_config(tmp_path)
    env, tsa = cfg[f"env:{pioenv}"], cfg["tsa"]
    assert cfg["platformio"]["default_envs"] == ["mega2560"]
    src_dir = Path(cfg["platformio"]["src_dir"])
    assert src_dir == ROOT / "firmware" / "src" and Path(cfg["platformio"]["include_dir"]) == ROOT / "firmware" / "include"
    sources: list[str] = []
    for item in env["build_src_filter"]:
        for sign, pattern in re.findall(r"([+-])<([^>]+)>", item):
            assert sign == "+"
            sources += sorted(str(p.resolve().relative_to(ROOT)) for p in src_dir.glob(pattern))
    assert sources == made["sources"].split()
    # PlatformIO splits each build_flags entry at white space (SCons ParseFlags)
    board = [f"-mmcu={env['board_build.mcu']}", f"-DF_CPU={env['board_build.f_cpu']}"]
    flags = [w for item in env["build_flags"] for w in item.split()]
    assert board + flags + tsa["c_flags"].split() == made["cflags"].split()
    assert board + flags + tsa["cxx_flags"].split() == made["cxxflags"].split()
    assert made["ldflags"].split() == [board[0], *tsa["link_flags"].split()]
    assert env["extra_scripts"] == ["pre:scripts/pio_flags.py"] and env["platform"] == "atmelavr"
    assert (env["upload_protocol"], int(env["upload_speed"])) == ("wiring", 115200)  # what tsactl's avrdude command uses
