"""The render scale of the next picture, chosen before it is drawn (no OpenGL here).

A software rasteriser's picture costs about ``p(scale) + k n`` ms of wall time: a part
that grows with the pixels drawn (llvmpipe's per-pixel work, the read-back), a part that
does not (the scale to the window, the blit, Python's part) and a part per triangle of the
track window (the vertex work, the window's upload), ``n`` triangles. The triangles of the
next picture are known before it is drawn (the window is picked and culled first), so the
scale can be lowered *before* a picture that would miss the budget, instead of after a run
of slow pictures.

:class:`ScalePicker` keeps, per scale, an estimate of ``p`` (the median of ``cost - k n``
over the last pictures at that scale) and estimates ``k`` from how the cost follows the
triangles at the scale drawn. The cost at a scale not drawn lately comes from the scale
drawn: when the pictures say which part of their cost is the pixels' (the wait for the
rasteriser and the read-back: ``pixel_ms``), that part in proportion to the pixels and the
rest as it is; otherwise the whole cost in proportion to the pixels (that overestimates a
step up by the scale-free part: the vertex work, the upload, the scale to the window and
the blit; it kept a 1280x720 window at scale 0.5 at idle). Going down is immediate (to the
largest scale predicted inside the budget); going up waits ``hold`` pictures after a change
and needs a prediction below ``up_margin`` of the budget (no back and forth; the prediction
of an unseen scale still overestimates, as the rasteriser's per-triangle work is scaled with
the pixels).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

# ms per triangle before any is measured: llvmpipe at idle, 2.5 ms of vertex work for 8 664
# triangles, plus the rasteriser's set-up (13.9 k instead of 15.9 k triangles: 1.9 ms less CPU)
K_PRIOR_MS = 0.5e-3
K_MAX_MS = 4.0e-3  # the slope is held within [0, K_MAX_MS] (a burst of load is no slope)


class ScalePicker:
    """Chooses the render scale of each picture from a prediction of its wall time.

    scales : the render scales, largest first.  budget_ms : wall ms a picture may take.
    up_margin : a step up needs a prediction below this fraction of the budget.  hold :
    pictures after a change before a step up.  window : pictures whose median gives a
    scale's ``p`` (one picture stretched by the machine's other programs does not move it;
    a lasting slowdown does within half the window).  stale : pictures after which a
    scale's own estimate is replaced by one from the scale last drawn.
    """

    def __init__(
        self,
        scales: Sequence[float] = (1.0, 0.75, 0.5),
        budget_ms: float = 12.0,
        *,
        up_margin: float = 0.85,
        hold: int = 30,
        window: int = 9,
        stale: int = 300,
    ) -> None:
        if list(scales) != sorted(scales, reverse=True) or not scales:
            raise ValueError(f"scales must be given largest first, got {scales!r}")
        self.scales = tuple(float(s) for s in scales)
        self.budget_ms, self.up_margin, self.hold = budget_ms, up_margin, hold
        self.window, self.stale = window, stale
        self.k = K_PRIOR_MS
        # (triangles, cost ms, pixels' part of it ms or None) of the last pictures per scale
        self._recent: dict[float, deque[tuple[float, float, float | None]]] = {}
        self._seen: dict[float, int] = {}  # picture count when each scale was last drawn
        self._n = 0  # pictures observed
        self._since_change = 0
        # running moments of (triangles, cost) at the scale drawn, for the slope k
        self._mom: tuple[float, float, float, float, float] | None = None
        self.predicted_ms = 0.0  # the prediction of the last chosen picture

    def _level(self, scale: float) -> float:
        """Median of the recent pictures' ``cost - k n`` at ``scale``, ms (the cost
        without the triangles' part)."""
        return _median([c - self.k * n for n, c, _ in self._recent[scale]])

    def predict(self, scale: float, triangles: int) -> float | None:
        """Predicted wall ms of a picture at ``scale`` with ``triangles`` (None: nothing
        measured yet). A scale not drawn lately: the prediction at the scale drawn last,
        in proportion to the pixels: its pixels' part when the pictures said it (the rest
        kept), else the whole cost (a step up is over- rather than under-estimated,
        whatever ``k`` is)."""
        if scale in self._recent and self._n - self._seen[scale] <= self.stale:
            return self._level(scale) + self.k * triangles
        if not self._seen:
            return None
        last = max(self._seen, key=self._seen.get)  # the scale drawn last
        ratio = (scale / last) ** 2
        recent = self._recent[last]
        if any(px is None for _, _, px in recent):
            return (self._level(last) + self.k * triangles) * ratio
        rest = _median([c - px - self.k * n for n, c, px in recent]) + self.k * triangles
        return max(rest, 0.0) + _median([px for _, _, px in recent]) * ratio

    def choose(self, current: float, triangles: int) -> float:
        """The scale of the next picture, drawn at ``current`` so far, with ``triangles``."""
        now = self.predict(current, triangles)
        if now is None:
            return current
        i = self.scales.index(current)
        pick = current
        if now > self.budget_ms:
            pick = self.scales[-1]
            for s in self.scales[i + 1 :]:
                if self.predict(s, triangles) <= self.budget_ms:
                    pick = s
                    break
        elif i > 0 and self._since_change >= self.hold:
            up = self.scales[i - 1]
            if self.predict(up, triangles) <= self.up_margin * self.budget_ms:
                pick = up
        if pick != current:
            self._since_change = 0
        self.predicted_ms = float(self.predict(pick, triangles))
        return pick

    def observe(
        self, scale: float, triangles: int, cost_ms: float, pixel_ms: float | None = None
    ) -> None:
        """A picture at ``scale`` with ``triangles`` took ``cost_ms`` wall ms, ``pixel_ms``
        of them growing with its pixels (None: not known)."""
        if pixel_ms is not None and not 0.0 <= pixel_ms <= cost_ms:
            raise ValueError(f"pixel_ms must be within 0..cost_ms, got {pixel_ms} of {cost_ms}")
        self._n += 1
        self._since_change += 1
        n, c = float(triangles), float(cost_ms)
        if scale not in self._recent or self._n - 1 - self._seen[scale] > self.stale:
            self._recent[scale] = deque(maxlen=self.window)
        self._recent[scale].append((n, c, None if pixel_ms is None else float(pixel_ms)))
        self._seen[scale] = self._n
        if self._mom is None or self._mom[4] != scale:
            self._mom = (n, c, 0.0, 0.0, scale)
            return
        mn, mc, vn, cnc, _ = self._mom
        b = 0.05  # slower than the level: a slope needs many pictures
        dn, dc = n - mn, c - mc
        mn, mc = mn + b * dn, mc + b * dc
        vn = (1 - b) * (vn + b * dn * dn)
        cnc = (1 - b) * (cnc + b * dn * dc)
        self._mom = (mn, mc, vn, cnc, scale)
        if vn > 300.0**2:  # the triangles vary enough to see the slope
            self.k = min(max(cnc / vn, 0.0), K_MAX_MS)


def _median(values: list[float]) -> float:
    """The median of ``values`` (the upper one of the two middle values)."""
    r = sorted(values)
    return r[len(r) // 2]
