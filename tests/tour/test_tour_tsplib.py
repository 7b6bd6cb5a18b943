"""TSPLIB reading/writing and TSPLIB tour lengths."""

from __future__ import annotations

import numpy as np
import pytest

from tspbot.errors import InputError
from tspbot.tour import solve_tour, tsplib

SQUARE = np.array([[0, 0], [3, 0], [3, 4], [0, 4]], float)


def test_round_trip(tmp_path):
    coords = np.array([[0, 0], [3, 0], [3.5, 4.25], [0, 4]], float)
    p = tsplib.write_tsplib(
        tmp_path / "sq.tsp", coords, name="sq", edge_weight_type="CEIL_2D", comment="x"
    )
    inst = tsplib.read_tsplib(p)
    assert inst.name == "sq"
    assert inst.edge_weight_type == "CEIL_2D"
    np.testing.assert_array_equal(inst.coords, coords)
    order = np.array([2, 0, 3, 1])
    t = tsplib.write_tour(tmp_path / "sq.tour", order, name="sq", comment="test")
    np.testing.assert_array_equal(tsplib.read_tour(t), order)
    assert t.read_text().splitlines()[-2:] == ["-1", "EOF"]


def test_tour_length_rounding():
    assert tsplib.tour_length(SQUARE, np.arange(4), "EUC_2D") == 14
    assert tsplib.tour_length(SQUARE, np.array([0, 2, 1, 3]), "EUC_2D") == 18
    tri = np.array([[0, 0], [1, 1], [2, 0]], float)  # sqrt(2) twice and 2
    assert tsplib.tour_length(tri, np.arange(3), "EUC_2D") == 1 + 1 + 2
    assert tsplib.tour_length(tri, np.arange(3), "CEIL_2D") == 2 + 2 + 2


def test_unsupported_and_broken_files(tmp_path):
    bad = tmp_path / "m.tsp"
    bad.write_text("NAME : m\nTYPE : TSP\nDIMENSION : 2\nEDGE_WEIGHT_TYPE : EXPLICIT\nEOF\n")
    with pytest.raises(InputError, match="EXPLICIT"):
        tsplib.read_tsplib(bad)
    short = tmp_path / "s.tsp"
    short.write_text(
        "DIMENSION : 3\nEDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION\n1 0 0\n2 1 1\nEOF\n"
    )
    with pytest.raises(InputError, match="DIMENSION"):
        tsplib.read_tsplib(short)
    with pytest.raises(InputError):
        tsplib.read_tsplib(tmp_path / "missing.tsp")
    t = tmp_path / "t.tour"
    t.write_text("TYPE : TOUR\nDIMENSION : 3\nTOUR_SECTION\n1\n2\n2\n-1\nEOF\n")
    with pytest.raises(InputError, match="permutation"):
        tsplib.read_tour(t)


def test_shared_instances(tsp_data):
    inst = tsplib.read_tsplib(tsp_data / "ml1k.tsp")
    assert inst.coords.shape == (1000, 2)
    assert inst.edge_weight_type == "EUC_2D"
    best = tsplib.read_tour(tsp_data / "ml1k.measured-best.tour")
    assert tsplib.tour_length(inst.coords, best, "EUC_2D") == 432_553
    assert tsplib.read_tsplib(tsp_data / "pla33810.tsp").edge_weight_type == "CEIL_2D"


def test_solver_on_ml1k(tsp_data):
    inst = tsplib.read_tsplib(tsp_data / "ml1k.tsp")
    res = solve_tour(inst.coords, max_kicks=20_000, seed=0)
    length = tsplib.tour_length(inst.coords, res.order, inst.edge_weight_type)
    assert res.crossings == 0
    assert length < 432_553 * 1.02  # within 2 % of the best known after a short search
