"""Process image and tag table: addresses, codecs (against python-snap7's helpers), validation."""

from __future__ import annotations

import struct

import pytest
from snap7 import util

from plc_emulator.config import parse_config
from plc_emulator.errors import PlcConfigError, PlcError
from plc_emulator.image import ProcessImage, TagDef, parse_address


@pytest.mark.parametrize(
    ("address", "expected"),
    [
        ("DB10.DBD4:REAL", ("DB", 10, 4, 0, "REAL", 1)),
        ("%I0.0", ("I", 0, 0, 0, "BOOL", 1)),
        ("%Q2.5", ("Q", 0, 2, 5, "BOOL", 1)),
        ("MW20:WORD", ("M", 0, 20, 0, "WORD", 1)),
        ("DB100.DBD64:REAL[16]", ("DB", 100, 64, 0, "REAL", 16)),
        ("%ID4:REAL", ("I", 0, 4, 0, "REAL", 1)),
        ("DB1.DBD20:TIME", ("DB", 1, 20, 0, "TIME", 1)),
    ],
)
def test_addresses_parse(address: str, expected: tuple) -> None:
    assert parse_address(address) == expected


def test_bad_address_says_how_to_write_one() -> None:
    with pytest.raises(PlcError, match=r"'DB10\.DBD4:REAL'.*%I0\.0"):
        parse_address("DB10.FOO")
    with pytest.raises(PlcError, match="not supported"):
        parse_address("DB1.DBB0:STRING[10]")


# One tag of every supported type, and the python-snap7 helper that reads the same bytes.
_TWINS = [
    ("b", "DB5.DBX0.3:BOOL", True, lambda buf: util.get_bool(buf, 0, 3)),
    ("by", "DB5.DBB1:BYTE", 200, lambda buf: util.get_byte(buf, 1)),
    ("w", "DB5.DBW2:WORD", 65000, lambda buf: util.get_word(buf, 2)),
    ("i", "DB5.DBW4:INT", -12345, lambda buf: util.get_int(buf, 4)),
    ("di", "DB5.DBD6:DINT", -2_000_000_000, lambda buf: util.get_dint(buf, 6)),
    ("r", "DB5.DBD10:REAL", 3.25, lambda buf: util.get_real(buf, 10)),
    ("lr", "DB5.DBD14:LREAL", -1.0e-300, lambda buf: util.get_lreal(buf, 14)),
    ("t", "DB5.DBD22:TIME", 1.5, lambda buf: struct.unpack(">i", buf[22:26])[0] / 1e3),
]


def test_codecs_write_the_bytes_snap7_reads() -> None:
    image = ProcessImage.build([TagDef.from_address(n, a) for n, a, _, _ in _TWINS])
    for name, _, value, _ in _TWINS:
        image[name] = value
    buf = image.areas[("DB", 5)]
    for name, _, value, snap7_get in _TWINS:
        assert snap7_get(buf) == pytest.approx(value), name
        assert image[name] == pytest.approx(value), name
    util.set_real(buf, 10, -7.5)
    util.set_bool(buf, 0, 3, False)
    assert image["r"] == -7.5 and image["b"] is False
    assert buf[0] == 0  # clearing bit 3 left the other bits of the byte alone (all zero)


def test_arrays_and_wrong_lengths() -> None:
    image = ProcessImage.build([TagDef.from_address("v", "DB7.DBD0:REAL[3]")])
    image["v"] = [1.0, 2.0, 3.0]
    assert image["v"] == [1.0, 2.0, 3.0]
    with pytest.raises(PlcError, match="holds 3 values; got 2"):
        image["v"] = [1.0, 2.0]


def test_config_reports_every_problem_at_once() -> None:
    bad = {
        "name": "x",
        "program": "m:C",
        "cycle_time_s": 0.001,
        "watchdog_s": 0.0001,
        "clock": "sometimes",
        "tags": [
            {"name": "a", "address": "DB10.NOPE"},
            {"name": "b", "address": "DB10.DBD0:REAL", "access": "write"},
            {"name": "c", "address": "DB1.DBD0:REAL"},
            {"name": "d", "address": "DB10.DBD4:REAL", "colour": "red"},
        ],
    }
    with pytest.raises(PlcConfigError) as info:
        parse_config(bad, source="bad.yaml")
    text = str(info.value)
    assert len(info.value.problems) == 6, text
    for fragment in (
        "watchdog_s",
        "clock: 'sometimes'",
        "tags[0] ('a').address",
        "tags[1] ('b').access",
        "system block",
        "tags[3]: unknown field(s) ['colour']",
    ):
        assert fragment in text
    assert text.count("bad.yaml") == 6


def test_duplicate_tags_and_small_areas_are_refused() -> None:
    tags = [TagDef.from_address("a", "DB3.DBD0:REAL"), TagDef.from_address("a", "DB3.DBD8:REAL")]
    with pytest.raises(PlcConfigError, match="declared twice") as info:
        ProcessImage.build(tags, sizes={("DB", 3): 4})
    assert "DB3 has size 4 bytes but its tags need 12" in str(info.value)


def test_read_only_tags_refuse_client_writes_but_not_the_program() -> None:
    image = ProcessImage.build(
        [
            TagDef.from_address("ro", "DB2.DBD0:REAL", access="read"),
            TagDef.from_address("rw", "DB2.DBD4:REAL"),
        ]
    )
    image["ro"] = 1.0  # the program may write anything
    with pytest.raises(PlcError, match=r"tag 'ro' \(DB2.DBD0:REAL\) is read-only"):
        image.write_external("ro", 2.0)
    image.write_external("rw", 3.0)
    assert image["ro"] == 1.0 and image["rw"] == 3.0
    assert image.read_only_overlap(("DB", 2), 2, 4).name == "ro"
    assert image.read_only_overlap(("DB", 2), 4, 4) is None


def test_unknown_tag_names_suggest_neighbours() -> None:
    image = ProcessImage.build([TagDef.from_address("unit1.slide_pos", "DB10.DBD0:REAL")])
    with pytest.raises(PlcError, match=r"no tag 'unit1.slid_pos'.*similar: unit1.slide_pos"):
        image.getter("unit1.slid_pos")


def test_inputs_are_latched_from_the_peripheral_buffer() -> None:
    image = ProcessImage.build([TagDef.from_address("x", "%ID0:REAL")])
    image.write_external("x", 4.5)
    assert image["x"] == 0.0  # the I image changes only at the start of a scan
    image.latch_inputs()
    assert image["x"] == 4.5
