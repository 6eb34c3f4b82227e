"""The simulated board is wired like the firmware's pin map: its bridge inputs and encoder lines
and its HX711's lines (tsasim --print-pins) are the pins of firmware/include/pins.h; and
docs/wiring.md's channel table documents that map (channel N = pins.h row N-1, with the Arduino
Mega 2560's header numbers)."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PINS_H = ROOT / "firmware" / "include" / "pins.h"
WIRING_MD = ROOT / "docs" / "wiring.md"
TSASIM = ROOT / "build" / "tsasim"


def _firmware_pin_map() -> list[dict[str, str]]:
    text = PINS_H.read_text()
    rows = re.findall(r"X\((\d+),\s*(\d),\s*([ABC]),\s*([A-L]),\s*(\d),\s*(\d),\s*([ABC]),\s*([A-L]),\s*(\d)\)", text)
    enc_port = re.search(r"#define PIN_ENC_PORT PORT([A-L])\b", text).group(1)
    enc_a = re.search(r"#define PIN_ENC_A\(c\) (.+)", text).group(1)
    enc_b = re.search(r"#define PIN_ENC_B\(c\) (.+)", text).group(1)
    g2_port = re.search(r"#define PIN_G2_PORT PORT([A-L])\b", text).group(1)
    g2_slp = re.search(r"#define PIN_G2_SLP\(c\) (.+)", text).group(1)
    g2_flt = re.search(r"#define PIN_G2_FLT\(c\) (.+)", text).group(1)
    out = []
    for ch, t1, u1, p1, b1, t2, u2, p2, b2 in rows:
        c = int(ch)
        out.append({"in1": f"OC{t1}{u1}/P{p1}{b1}", "in2": f"OC{t2}{u2}/P{p2}{b2}",
                    "encoder_a": f"P{enc_port}{eval(enc_a, {'c': c})}",
                    "encoder_b": f"P{enc_port}{eval(enc_b, {'c': c})}",
                    "g2_slp": f"P{g2_port}{eval(g2_slp, {'c': c})}",
                    "g2_flt": f"P{g2_port}{eval(g2_flt, {'c': c})}"})
    assert [int(r[0]) for r in rows] == list(range(len(rows))), "pins.h: channel rows out of order"
    return out


def _firmware_hx711_pins() -> dict[str, str]:
    text = PINS_H.read_text()
    port = re.search(r"#define PIN_HX711_PORT PORT([A-L])\b", text).group(1)
    sck = re.search(r"#define PIN_HX711_SCK (\d)\b", text).group(1)
    dout = re.search(r"#define PIN_HX711_DOUT (\d)\b", text).group(1)
    return {"sck": f"P{port}{sck}", "dout": f"P{port}{dout}"}


def _sim_pin_map() -> dict:
    if not TSASIM.is_file():
        pytest.fail(f"needs {TSASIM}: run `make sim`")
    return json.loads(subprocess.run([str(TSASIM), "--print-pins"], capture_output=True, text=True, check=True).stdout)


def test_simulated_board_is_wired_like_pins_h() -> None:
    sim = _sim_pin_map()
    firmware = _firmware_pin_map()
    assert len(firmware) == 4
    assert sim["channels"] == firmware
    assert sim["hx711"] == _firmware_hx711_pins()


# The Arduino Mega 2560's header number of each AVR pin the map uses (from the board's schematic
# and its pins_arduino.h), the reference for the doc's "D" numbers.
MEGA_HEADER = {"PB0": "D53", "PB1": "D52", "PB2": "D51", "PB3": "D50", "PB4": "D10", "PB5": "D11",
               "PB6": "D12", "PB7": "D13", "PE3": "D5", "PE4": "D2", "PE5": "D3", "PH3": "D6", "PH4": "D7",
               "PH5": "D8", "PL3": "D46", "PL4": "D45",
               "PC0": "D37", "PC1": "D36", "PC2": "D35", "PC3": "D34", "PC4": "D33", "PC5": "D32", "PC6": "D31",
               "PC7": "D30", "PA0": "D22", "PA1": "D23"}


def _wiring_table() -> dict[int, dict[str, str]]:
    """docs/wiring.md's channel table: channel number -> the four columns as written."""
    rows = re.findall(r"^\| (\d) \| [^|]+\|" + r" ([^|]+?) \|" * 4 + r"\s*$", WIRING_MD.read_text(), re.M)
    return {int(r[0]): dict(zip(("encoder_a", "encoder_b", "in1", "in2"), r[1:])) for r in rows
            if not any("ADC" in col for col in r)}  # not the G2 table's rows (CS on an ADC input)


def _g2_wiring_table() -> dict[int, dict[str, str]]:
    """docs/wiring.md's Pololu G2 table: channel number -> its SLP and FLT columns as written."""
    rows = re.findall(r"^\| (\d) \|" + r" ([^|]+?) \|" * 5 + r"\s*$", WIRING_MD.read_text(), re.M)
    return {int(r[0]): {"g2_slp": r[4], "g2_flt": r[5]} for r in rows if "ADC" in r[3]}


def _as_documented(pin: str) -> str:
    """A pins.h pin ("OC3A/PE3" or "PB0") as the doc writes it: "OC3A PE3 / **D5**"."""
    port_pin = pin.split("/")[-1]
    return f"{pin.replace('/', ' ')} / **{MEGA_HEADER[port_pin]}**"


def test_wiring_doc_table_is_the_pin_map_numbered_from_1() -> None:
    doc = _wiring_table()
    firmware = _firmware_pin_map()
    assert sorted(doc) == [1, 2, 3, 4]
    for number, columns in doc.items():
        expected = {key: _as_documented(pin) for key, pin in firmware[number - 1].items() if key in columns}
        assert columns == expected, f"docs/wiring.md channel {number}"
    g2 = _g2_wiring_table()
    assert sorted(g2) == [1, 2, 3, 4]
    for number, columns in g2.items():
        expected = {key: _as_documented(firmware[number - 1][key]) for key in ("g2_slp", "g2_flt")}
        assert columns == expected, f"docs/wiring.md G2 table, channel {number}"


def test_wiring_doc_names_the_hx711_lines_of_pins_h() -> None:
    pins = _firmware_hx711_pins()
    row = re.search(r"^\| HX711 [^|]+\| (\S+) / (\S+) \| (\S+) / (\S+) \|\s*$", WIRING_MD.read_text(), re.M)
    assert row is not None, "docs/wiring.md: no HX711 row"
    assert row.groups() == (pins["sck"], pins["dout"], MEGA_HEADER[pins["sck"]], MEGA_HEADER[pins["dout"]])
