from __future__ import annotations

import pytest

from tspbot.errors import ParameterError
from tspbot.units import parse_length, parse_size


@pytest.mark.parametrize("text,mm", [("0.3mm", 0.3), ("2cm", 20.0), ("1in", 25.4), ("5", 5.0),
                                     (" 1.5 MM ", 1.5), ("72pt", 25.4), ("1e1mm", 10.0)])
def test_parse_length(text, mm):
    assert parse_length(text) == pytest.approx(mm)


@pytest.mark.parametrize("text,size", [("315x250mm", (315, 250)), ("30x25cm", (300, 250)),
                                       ("a4", (210, 297)), ("A4-landscape", (297, 210)),
                                       ("10cmx50mm", (100, 50)), ("3600 x 400", (3600, 400))])
def test_parse_size(text, size):
    assert parse_size(text) == pytest.approx(size)


@pytest.mark.parametrize("bad", ["", "abc", "0x10mm", "-5x10mm", "10x10furlong", "a9"])
def test_bad_sizes(bad):
    with pytest.raises(ParameterError):
        parse_size(bad)


def test_bad_length_unit():
    with pytest.raises(ParameterError, match="unit"):
        parse_length("3parsec")
