"""Register encodings and scaling of the tag maps."""

import math

import pytest

from gluedose.runtime._tags import ModbusTag, decode_registers, encode_registers


@pytest.mark.parametrize("encoding", ["float32", "float64", "int16", "uint16", "int32", "uint32"])
@pytest.mark.parametrize("order", ["big", "little"])
def test_encode_decode_round_trip(encoding, order):
    tag = ModbusTag(0, encoding=encoding, word_order=order, scale=0.1, offset=-5.0)
    regs = encode_registers(12.3, tag)
    assert len(regs) == tag.count
    assert all(0 <= r <= 0xFFFF for r in regs)
    assert decode_registers(regs, tag) == pytest.approx(12.3, abs=1e-5)


def test_float32_abcd_is_the_ieee_pattern_most_significant_word_first():
    assert encode_registers(1.0, ModbusTag(0)) == [0x3F80, 0x0000]
    assert encode_registers(1.0, ModbusTag(0, word_order="little")) == [0x0000, 0x3F80]


def test_vfd_style_scaled_integer():
    tag = ModbusTag(0, encoding="uint16", scale=0.01)  # 0.01 Hz per count
    assert encode_registers(50.0, tag) == [5000]
    assert decode_registers([1234], tag) == pytest.approx(12.34)


@pytest.mark.parametrize(("value", "encoding"), [(1e6, "int16"), (-1.0, "uint16"),
                                                 (math.nan, "int32")])
def test_values_that_do_not_fit_are_refused(value, encoding):
    with pytest.raises(ValueError, match=encoding):
        encode_registers(value, ModbusTag(0, encoding=encoding))
