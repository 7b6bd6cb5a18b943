"""Property suite: the art pipeline on random small images and parameters.

Whatever the image, ``tspbot.pipeline.art`` either returns a consistent drawing or raises a
:class:`~tspbot.errors.TspBotError`; every tour visits exactly its layer's stipples; strokes stay on the
canvas; the report's totals add up.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st

from tspbot.errors import TspBotError
from tspbot.pipeline import ArtOptions, art


def _image(kind: str, h: int, w: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "noise":
        return (rng.random((h, w, 3)) * 255).astype(np.uint8)
    if kind == "flat":
        return np.broadcast_to((rng.random(3) * 255).astype(np.uint8), (h, w, 3)).copy()
    if kind == "blobs":  # a few colour discs on white
        yy, xx = np.mgrid[0:h, 0:w]
        img = np.full((h, w, 3), 255, np.uint8)
        for _ in range(3):
            cy, cx, r = rng.random() * h, rng.random() * w, 1 + rng.random() * max(h, w) / 2
            img[(yy - cy) ** 2 + (xx - cx) ** 2 < r * r] = (rng.random(3) * 255).astype(np.uint8)
        return img
    g = np.linspace(0, 1, w)[None, :, None] * np.linspace(1, 0.2, h)[:, None, None]  # "ramp"
    return (np.broadcast_to(g, (h, w, 3)) * rng.random(3) * 255).astype(np.uint8)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["noise", "flat", "blobs", "ramp"]),
       h=st.integers(1, 24), w=st.integers(1, 24), img_seed=st.integers(0, 2**16),
       points=st.integers(1, 300), palette=st.sampled_from(["cmyk", "kmeans:2", "triplus"]),
       stippler=st.sampled_from(["lbg", "wvs"]), seed=st.integers(0, 2**16),
       closed=st.booleans())
def test_art_pipeline_properties(kind, h, w, img_seed, points, palette, stippler, seed, closed):
    _check_art(kind, h, w, img_seed, points, palette, stippler, seed, closed, may_refuse=True)


#: The only refusals a valid image may get: nothing dark enough to draw, or too few points for a line.
REFUSALS = ("no ink to draw", "too few for any pen")


@pytest.mark.parametrize("case", [
    ("ramp", 24, 24, 1, 300, "cmyk", "lbg", 0, True),
    ("noise", 20, 12, 2, 250, "kmeans:2", "wvs", 5, False),
    ("blobs", 16, 24, 7, 300, "triplus", "lbg", 3, True),
])
def test_art_pipeline_properties_on_ordinary_images(case):
    """The property test must not pass by refusing: these ordinary cases have to make a drawing."""
    _check_art(*case, may_refuse=False)


def _check_art(kind, h, w, img_seed, points, palette, stippler, seed, closed, *, may_refuse):
    img = _image(kind, h, w, img_seed)
    opts = ArtOptions(points=points, palette=palette, stippler=stippler, seed=seed, closed=closed)
    try:
        res = art(img, opts)
    except TspBotError as exc:
        msg = str(exc)
        assert may_refuse, f"an ordinary image was refused: {msg}"
        note(f"clear refusal: {msg}")
        event("refused with a TspBotError")
        assert msg
        assert "\n" not in msg.strip()
        assert any(r in msg for r in REFUSALS), f"refused for an unexpected reason: {msg}"
        return
    if may_refuse:
        event("drawing made")
    d, rep = res.drawing, res.report
    W, H = d.width_mm, d.height_mm
    assert W > 0
    assert H > 0
    assert np.isfinite(W)
    assert np.isfinite(H)

    nonempty = [s for s in res.stipples_px if len(s)]
    assert len(nonempty) == len(res.tours_mm) == len(d.layers)
    for pts_px, tour_mm, layer in zip(nonempty, res.tours_mm, d.layers, strict=True):
        # stipples inside the image
        assert np.all(pts_px >= 0)
        assert np.all(pts_px[:, 0] <= img.shape[1])
        assert np.all(pts_px[:, 1] <= img.shape[0])
        # the tour is a permutation of the layer's stipples (same multiset of points)
        pts_mm = pts_px * res.scale_mm_per_px + np.asarray(res.offset_mm)
        assert tour_mm.shape == pts_mm.shape
        a = pts_mm[np.lexsort(pts_mm.T[::-1])]
        b = tour_mm[np.lexsort(tour_mm.T[::-1])]
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        # strokes inside the canvas (a pen never leaves the paper)
        for stroke in layer.strokes:
            p = np.asarray(stroke.points)
            assert np.all(np.isfinite(p))
            assert np.all(p >= -1e-9)
            assert np.all(p[:, 0] <= W + 1e-9)
            assert np.all(p[:, 1] <= H + 1e-9)
            if stroke.beziers is not None and len(stroke.beziers):
                from tspbot.path import sample_chain

                c = sample_chain(np.asarray(stroke.beziers), 0.25)
                over = max(float(-c.min()), float((c[:, 0] - W).max()), float((c[:, 1] - H).max()))
                assert over <= 1e-6, f"the smoothed stroke leaves the {W:.1f} x {H:.1f} mm canvas by {over:.4f} mm"

    # report totals consistent with the layers and the outputs
    layers = rep["layers"]
    tot = rep["totals"]
    assert tot["points"] == sum(la["points"] for la in layers) == sum(len(s) for s in res.stipples_px)
    assert abs(tot["tour_length_mm"] - sum(la["tour_length_mm"] for la in layers)) < 1e-2
    drawn = [la for la in layers if la["points"] > 0]
    assert [la["pen"] for la in drawn] == [layer.pen.name for layer in d.layers]
    for la, tour in zip(drawn, res.tours_mm, strict=True):
        seg = np.diff(np.vstack([tour, tour[:1]]) if closed else tour, axis=0)
        length = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
        assert abs(la["tour_length_mm"] - length) <= 1e-3 + 1e-6 * length
    assert rep["canvas_mm"] == [W, H]
