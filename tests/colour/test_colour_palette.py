"""Palette files: format, validation messages, presets."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from tspbot.colour import list_palettes, load_palette, palette_to_toml, parse_palette, preset_names
from tspbot.drawing import Pen
from tspbot.errors import InputError, ParameterError


def test_presets_ship_and_load():
    names = preset_names()
    for want in ("cmyk", "cmy+k", "stabilo88", "triplus"):
        assert want in names
    assert set(names) | {"cmyk", "kmeans:K"} == set(list_palettes())
    for n in names:
        pal = load_palette(n)
        assert len(pal.pens) >= 4
        assert len({p.name for p in pal.pens}) == len(pal.pens)


def test_file_roundtrip(tmp_path):
    pens = [Pen("cyan", "#00a0e0", 0.3), Pen("Stabilo \"88\"/41", "#1f4e9e", 0.4)]
    text = palette_to_toml(pens, overrides={"cyan": 1200}, comments=["mine"],
                           pen_comments={"cyan": "my favourite"})
    p = tmp_path / "mine.toml"
    p.write_text(text)
    pal = load_palette(p)
    assert pal.pens == pens
    assert pal.overrides == {"cyan": 1200}
    assert pal.source == str(p)


def test_colour_spellings():
    pal = parse_palette({"pen": [
        {"name": "a", "color": "#ABC"},
        {"name": "b", "colour": [0, 160, 224]},
        {"name": "c", "color": [0.0, 0.5, 1.0]},
        {"name": "d", "color": "1f4e9e", "width_mm": 0.5},
    ]})
    assert [p.color for p in pal.pens] == ["#aabbcc", "#00a0e0", "#0080ff", "#1f4e9e"]
    assert pal.pens[3].width_mm == 0.5
    assert pal.pens[0].width_mm == 0.3


def _write(tmp_path, text):
    p = tmp_path / "pens.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text,match", [
    ('[[pen]]\nname = "cyan"\ncolor = "#00a0eg"\n', r"pen 'cyan'.*colour '#00a0eg'"),
    ('[[pen]]\nname = "cyan"\ncolor = [300, 0, 0]\n', r"pen 'cyan'.*colour"),
    ('[[pen]]\nname = "x"\ncolor = "#000000"\n[[pen]]\nname = "x"\ncolor = "#ff0000"\n',
     "duplicate pen name 'x'"),
    ('paper = "#ffffff"\n', "has no pens"),
    ('', "has no pens"),
    ('[[pen]]\nname = "white"\ncolor = "#ffffff"\n', r"pen 'white'.*as light as the paper"),
    ('[[pen]]\nname = "snow"\ncolor = "#fbfbfb"\n', r"pen 'snow'.*as light as the paper"),
    ('[[pen]]\nname = "cyan"\n', r"pen 'cyan'.*needs a color"),
    ('[[pen]]\ncolor = "#000000"\n', r"pen #1.*name"),
    ('[[pen]]\nname = "k"\ncolor = "#000000"\nwidht_mm = 0.3\n', r"pen 'k'.*unknown key.*widht_mm"),
    ('[[pen]]\nname = "k"\ncolor = "#000000"\nwidth_mm = -1\n', r"pen 'k'.*width_mm"),
    ('[[pen]]\nname = "k"\ncolor = "#000000"\npoints = -5\n', r"pen 'k'.*points"),
    ('[[pen]\nname = "k"\n', "not valid TOML"),
    ('pens = 3\n', "unknown key"),
])
def test_bad_palette_files_name_file_and_pen(tmp_path, text, match):
    p = _write(tmp_path, text)
    with pytest.raises(InputError, match=match) as ei:
        load_palette(p)
    assert str(p) in str(ei.value)


def test_missing_and_unknown():
    with pytest.raises(InputError, match="does not exist"):
        load_palette("/nonexistent/pens.toml")
    with pytest.raises(ParameterError, match=r"unknown palette preset 'nosuch'.*cmy\+k"):
        load_palette("nosuch")


def test_preset_files_are_valid_toml_with_comments_saying_approximate():
    for n in ("stabilo88", "triplus"):
        body = Path(load_palette(n).source).read_text(encoding="utf-8")
        assert "APPROXIMATE" in body
        tomllib.loads(body)


def test_non_white_paper():
    pal = parse_palette({"paper": "#fff5e0", "pen": [{"name": "k", "color": "#000000"}]})
    assert pal.paper == "#fff5e0"
    with pytest.raises(InputError, match="as light as the paper"):
        parse_palette({"paper": "#808080", "pen": [{"name": "g", "color": "#8a8a8a"}]})
