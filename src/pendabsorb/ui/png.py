"""Server-side PNG of the time histories (Pillow, which Bokeh already depends on).

Bokeh's own PNG export needs a browser driver on the server; this small renderer draws
phi(t) and u(t) - u_s (numerical blue, multiple scales orange) so the download works anywhere.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageDraw

_W, _H, _PAD = 900, 620, 60


def _panel(draw, box, t, series, title, ylab):
    x0, y0, x1, y1 = box
    draw.rectangle(box, outline=(0, 0, 0))
    draw.text((x0, y0 - 18), title, fill=(0, 0, 0))
    draw.text((x0 - 55, (y0 + y1) // 2), ylab, fill=(0, 0, 0))
    vals = np.concatenate([np.asarray(s, float)[np.isfinite(s)] for s, _ in series] + [np.zeros(1)])
    lo, hi = float(vals.min()), float(vals.max())
    if hi - lo < 1e-300:
        lo, hi = lo - 1, hi + 1
    tlo, thi = float(t[0]), float(t[-1]) if len(t) > 1 else float(t[0]) + 1
    for frac in (0.0, 0.5, 1.0):
        yv = lo + frac * (hi - lo)
        yp = y1 - frac * (y1 - y0)
        draw.text((x0 - 55, yp - 6), f"{yv:.3g}", fill=(80, 80, 80))
        tv = tlo + frac * (thi - tlo)
        draw.text((x0 + frac * (x1 - x0) - 10, y1 + 4), f"{tv:.4g}", fill=(80, 80, 80))
    for s, color in series:
        s = np.asarray(s, float)
        ok = np.isfinite(s)
        if ok.sum() < 2:
            continue
        xs = x0 + (np.asarray(t)[ok] - tlo) / (thi - tlo) * (x1 - x0)
        ys = y1 - (s[ok] - lo) / (hi - lo) * (y1 - y0)
        draw.line(list(zip(xs.tolist(), ys.tolist())), fill=color, width=1)


def render_time_histories(result, params, model) -> bytes:
    """PNG bytes of phi(t) and u(t) - u_s for ``result`` (a :class:`~pendabsorb.service.RunResult`)."""
    img = Image.new("RGB", (_W, _H), "white")
    d = ImageDraw.Draw(img)
    if result is None or params is None:
        d.text((_PAD, _PAD), "no valid run yet", fill=(0, 0, 0))
    else:
        t = result.full["t"]
        us = params.u_s(model)
        blue, orange = (31, 119, 180), (255, 127, 14)
        s1 = [(result.full["phi"], blue)]
        s2 = [(result.full["u"] - us, blue)]
        if result.mst is not None and "phi" in result.mst:
            s1.append((result.mst["phi"], orange))
            if "u" in result.mst:
                s2.append((result.mst["u"] - us, orange))
        _panel(d, (_PAD + 10, 40, _W - 20, _H // 2 - 30), t, s1,
               f"phi(t) [rad]: numerical (blue), multiple scales (orange); model {model}, eps = {params.eps:g}",
               "phi")
        _panel(d, (_PAD + 10, _H // 2 + 20, _W - 20, _H - 40), t, s2, "u(t) - u_s [m]", "u")
        d.text((_W // 2 - 20, _H - 20), "t [s]", fill=(0, 0, 0))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()
