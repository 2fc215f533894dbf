"""A sensor stream in lockstep with the physics steps, for tests that must not race the
machine's speed.

:class:`LockstepReceiver` is a real UDP receiver (datagrams over 127.0.0.1, decoded by the
product's parser) whose clock is virtual: each ``poll`` is one physics step of ``dt`` later,
and before it drains the socket it sends, through a real :class:`UdpSender`, every sample of
the profile that is due by then (faults included: NaN, missing channel, clock jump,
drop-out). Whatever the load, step k sees exactly the samples of the profile up to k dt, so
stalls, fades and reconnects happen at the same steps on a fast and a slow machine.
"""

from __future__ import annotations

import time

from skeleton_exudyn.core.sensor_profile import ForceProfile
from skeleton_exudyn.ui.sensor_sim import UdpSender
from skeleton_exudyn.ui.sensors import UdpReceiver

ARRIVAL_WAIT = 5.0  # s of wall time a sent datagram may take to arrive (loopback: microseconds)


class LockstepReceiver(UdpReceiver):
    """UDP receiver on host:port whose clock advances by ``dt`` per poll, fed by ``profile``
    (looped) on that clock."""

    def __init__(self, host: str, port: int, profile: ForceProfile, dt: float) -> None:
        self.t = 0.0
        super().__init__(host, port, clock=lambda: self.t)
        self.profile, self.dt = profile, dt
        self.polls = 0
        self.k = 0  # next sample of the profile
        self.sender = UdpSender("127.0.0.1", self.port)
        self.sender.clock = lambda: self.t

    def _send_due(self) -> int:
        """Send every sample due by the present virtual time; returns how many went out."""
        p, sent = self.profile, 0
        period = 1.0 / p.rate
        while self.k * period <= self.t + 1e-9:
            elapsed = self.k * period
            tp = elapsed % p.duration if p.duration > 0 else elapsed
            faults = p.faults_at(tp)
            self.k += 1
            if "drop" in faults:
                continue
            self.sender.send(elapsed + p.clock_shift(tp), p.at(tp), faults)
            sent += 1
        return sent

    def poll(self):
        self.t = self.polls * self.dt
        self.polls += 1
        expected = self._send_due()
        samples, bad = [], []
        deadline = time.monotonic() + ARRIVAL_WAIT
        while True:
            s, b = super().poll()
            samples += s
            bad += b
            if len(samples) + len(bad) >= expected or time.monotonic() > deadline:
                return samples, bad
            time.sleep(0.0005)

    def close(self) -> None:
        self.sender.close()
        super().close()
