"""Live telemetry out of ``play`` and ``run`` (``--telemetry udp://HOST:PORT`` or
``lsl://NAME``), for dashboards, coaches' screens, PlotJuggler and haptics.

UDP: one JSON object per datagram, flat keys in SI units (PlotJuggler's "UDP server" with
the JSON protocol reads it as it is; its ``timestamp`` option takes the sim time from the
``timestamp`` key; its default port is 9870)::

    {"timestamp": 12.34, "t": 12.34, "s": 180.2, "speed": 24.1, "speed_kmh": 86.8,
     "g": 1.82, "load_lf": 310.0, "load_rf": 295.1, "load_lr": 402.3, "load_rr": 398.7,
     "load_sum": 1406.1, "m_alpha": 12.0, "m_hs": 0.0, "delta": -0.12, "x": ..., "y": ...,
     "z": ..., "lateral": 0.05}

``delta`` (run minus ghost at the present station, s; + = behind) is null without a ghost
(and before the common start); ``load_*``
are the runner normal forces of contacts 1-4 (left front, right front, left rear, right
rear), N. LSL: an irregular-rate float64 stream of type ``Telemetry`` with the numeric keys
of :data:`FIELDS` as channels (NaN for a missing delta).

Never slows the loop: the socket is non-blocking and a datagram that does not fit the
socket's buffer is dropped (counted); records are sent at most ``rate`` times per wall
second (default 60 Hz, one per frame of play at 60 fps), the rest are skipped before they
are built.
"""

from __future__ import annotations

import json
import math
import socket
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from skeleton_exudyn.analysis.coaching import StationClock
from skeleton_exudyn.analysis.telemetry import LiveGLoad
from skeleton_exudyn.run.results import at_stations

DEFAULT_RATE = 60.0  # Hz
MAX_COSTS = 100_000  # records whose cost is kept for the median (28 min at 60 Hz)
FIELDS = (
    "t",
    "s",
    "speed",
    "g",
    "load_lf",
    "load_rf",
    "load_lr",
    "load_rr",
    "m_alpha",
    "m_hs",
    "delta",
    "x",
    "y",
    "z",
    "lateral",
)


def state_record(
    state: Any, diag: Any, g_load: float, moments: tuple[float, float], delta: float | None
) -> dict[str, Any]:
    """The telemetry record of one state (SledState, StepDiagnostics), SI units."""
    vel = state.vel
    speed = math.sqrt(float(vel[0]) ** 2 + float(vel[1]) ** 2 + float(vel[2]) ** 2)
    lam = [float(v) for v in diag.lam]
    t = float(state.t)
    return {
        "timestamp": t,
        "t": t,
        "s": float(diag.s),
        "speed": speed,
        "speed_kmh": 3.6 * speed,
        "g": float(g_load),
        "load_lf": lam[0],
        "load_rf": lam[1],
        "load_lr": lam[2],
        "load_rr": lam[3],
        "load_sum": sum(lam),
        "m_alpha": float(moments[0]),
        "m_hs": float(moments[1]),
        "delta": None if delta is None or not math.isfinite(delta) else float(delta),
        "x": float(state.pos[0]),
        "y": float(state.pos[1]),
        "z": float(state.pos[2]),
        "lateral": float(getattr(diag, "u", 0.0)),
    }


def parse_url(url: str) -> tuple[str, str, int]:
    """``udp://HOST:PORT`` -> ("udp", host, port); ``lsl://NAME`` -> ("lsl", name, 0)."""
    scheme, sep, rest = url.partition("://")
    if not sep or scheme not in ("udp", "lsl") or not rest:
        raise ValueError(f"--telemetry must be udp://HOST:PORT or lsl://NAME, got {url!r}")
    if scheme == "lsl":
        return scheme, rest, 0
    host, _, port = rest.rpartition(":")
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"--telemetry udp://HOST:PORT needs a port number, got {url!r}") from None
    if not host or not 0 < p < 65536:
        raise ValueError(f"--telemetry udp://HOST:PORT with a port in 1..65535, got {url!r}")
    return scheme, host, p


class TelemetryOutlet:
    """A rate-capped, non-blocking outlet (see the module docstring)."""

    def __init__(
        self, url: str, rate: float = DEFAULT_RATE, clock: Callable[[], float] = time.perf_counter
    ) -> None:
        if not rate > 0:
            raise ValueError(f"--telemetry-rate must be > 0 Hz, got {rate}")
        self.url, self.rate, self.clock = url, rate, clock
        self.kind, host, port = parse_url(url)
        self.sent = self.dropped = self.skipped = 0
        self.send_s = 0.0
        self.costs: list[float] = []  # s per record, the first MAX_COSTS (for the median)
        self._next = -math.inf
        if self.kind == "udp":
            # resolved once: a name that does not resolve is a bad --telemetry (exit 2), not
            # a silent drop of every record with a name lookup per send
            try:
                host = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][0]
            except (OSError, UnicodeError) as e:
                why = getattr(e, "strerror", None) or str(e)
                raise ValueError(f"--telemetry {url}: cannot resolve the host ({why})") from None
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.setblocking(False)
            self.addr = (host, port)
        else:
            import pylsl

            info = pylsl.StreamInfo(host, "Telemetry", len(FIELDS), 0.0, pylsl.cf_double64, host)
            chans = info.desc().append_child("channels")
            for f in FIELDS:
                chans.append_child("channel").append_child_value("label", f)
            self.outlet = pylsl.StreamOutlet(info)

    def offer(self, build: Callable[[], dict[str, Any]]) -> bool:
        """Send ``build()`` unless the rate cap says wait; True when a record went out."""
        now = self.clock()
        if now < self._next:
            self.skipped += 1
            return False
        self._next = max(self._next + 1.0 / self.rate, now)
        t0 = time.perf_counter()
        record = build()
        if self.kind == "udp":
            try:
                self.sock.sendto(json.dumps(record).encode(), self.addr)
                self.sent += 1
            except OSError:  # a full buffer, nobody listening (ICMP): dropped, never waited on
                self.dropped += 1
        else:
            v = [record.get(f) for f in FIELDS]
            self.outlet.push_sample([math.nan if x is None else float(x) for x in v])
            self.sent += 1
        cost = time.perf_counter() - t0
        self.send_s += cost
        if len(self.costs) < MAX_COSTS:
            self.costs.append(cost)
        return True

    def stats(self) -> dict[str, Any]:
        """The result's ``telemetry`` entry: url, rate cap, counts and the mean cost of a
        record (build + JSON + send), us."""
        return {
            "telemetry": {
                "url": self.url,
                "rate_cap_hz": self.rate,
                "sent": self.sent,
                "dropped": self.dropped,
                "skipped": self.skipped,
                # wall time per record sent: building it, JSON and the send
                "cost_us_mean": 1e6 * self.send_s / self.sent if self.sent else 0.0,
                "cost_us_median": 1e6 * float(np.median(self.costs)) if self.costs else 0.0,
            }
        }

    def close(self) -> None:
        """Close the socket / drop the LSL outlet."""
        if self.kind == "udp":
            self.sock.close()
        else:
            del self.outlet


class SessionTelemetry:
    """The outlet as a per-step observer of ``skeleton run``'s session (rate-capped by the
    wall clock; the g-load from the last three states). ghost : the ghost's arrays (``t``,
    ``s``; None: no ghost): both are timed from the later of their two starts, as in play,
    and ``delta`` is the run's elapsed time minus the ghost's at the present station."""

    def __init__(self, outlet: TelemetryOutlet, ghost: Any = None) -> None:
        self.outlet = outlet
        self.gload = LiveGLoad()
        self.ghost = ghost
        self.clock: StationClock | None = None
        self.t0: float | None = None
        self.prev: tuple[float, float] | None = None

    def _delta(self, t: float, s: float) -> float | None:
        if self.ghost is None:
            return None
        if self.clock is None:  # the first state: the common start station
            s0 = max(s, float(self.ghost["s"][0]))
            self.clock = StationClock(self.ghost["t"], self.ghost["s"], s0)
        s0 = self.clock.s_start
        if self.t0 is None and s >= s0:
            t_prev, s_prev = self.prev if self.prev is not None else (t, s)
            self.t0 = float(at_stations(np.array([t_prev, t]), np.array([s_prev, s]), [s0])[0])
            if not math.isfinite(self.t0):
                self.t0 = t
        self.prev = (t, s)
        return None if self.t0 is None else self.clock.delta(t - self.t0, s)

    def __call__(self, session: Any) -> None:
        state = session.state
        g = self.gload.add(state.t, state.vel, state.quat)
        delta = self._delta(float(state.t), float(session.diag.s))
        self.outlet.offer(lambda: state_record(state, session.diag, g, session.moments, delta))

    def stats(self) -> dict[str, Any]:
        """The outlet's counts for the run's result."""
        return self.outlet.stats()
