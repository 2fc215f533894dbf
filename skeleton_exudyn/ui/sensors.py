"""Force-sensor receivers of the instrumented sled and the play input that steers with them.

Receivers never block the loop: UDP and OSC read a non-blocking socket until it is empty,
once per physics step; LSL looks for its stream in a background thread and then pulls the
inlet's buffered chunk with a zero timeout. Each returns decoded
:class:`~skeleton_exudyn.core.sensors.Sample` s stamped with the receiver's clock, and one
line per sample it could not use. The mapping and the stream's health rules are pygame-free
in :mod:`skeleton_exudyn.core.sensors` and :mod:`skeleton_exudyn.core.sensor_link`.

No pygame here: the sensor simulator and calibration import this module without a window.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from skeleton_exudyn.core.sensor_link import SensorLink
from skeleton_exudyn.core.sensors import (
    CHANNELS,
    DEFAULT_LSL_NAME,
    MAX_DATAGRAM,
    OSC_ADDRESS,
    Sample,
    SampleError,
    SensorConfig,
    SensorMapping,
    default_mapping,
    parse_datagram,
    read_calibration,
    sample_from_values,
)
from skeleton_exudyn.core.stepping import SledState, StepDiagnostics

MAX_PER_POLL = 2000  # datagrams read per poll at most (a flood cannot hold the loop)

Polled = tuple[list[Sample], list[str]]


def parse_address(text: str, default_host: str = "0.0.0.0") -> tuple[str, int]:
    """``PORT`` or ``HOST:PORT`` -> (host, port); ValueError naming the text otherwise."""
    host, _, port = text.rpartition(":")
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"expected PORT or HOST:PORT, got {text!r}") from None
    if not 0 < p < 65536:
        raise ValueError(f"{text}: expected a port in 1..65535, got {p}")
    host = host or default_host
    try:  # resolved once: a name that does not resolve is bad input, not a lookup per datagram
        socket.getaddrinfo(host, p, socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as e:
        why = getattr(e, "strerror", None) or str(e)
        raise ValueError(f"{text}: cannot resolve the host {host!r} ({why})") from None
    return host, p


class _DatagramReceiver:
    """A bound, non-blocking UDP socket drained on each poll."""

    transport = "udp"

    def __init__(self, host: str, port: int, clock: Callable[[], float] = time.time) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((host, port))
        except OSError as e:
            self.sock.close()
            raise OSError(e.errno, f"cannot listen on {host}:{port} ({e.strerror})") from None
        self.sock.setblocking(False)
        self.host, self.port = host, self.sock.getsockname()[1]
        self.now = clock

    @property
    def where(self) -> str:
        """Transport and address, for messages and the HUD."""
        return f"{self.transport} {self.host}:{self.port}"

    def poll(self) -> Polled:
        """Every datagram waiting now: (samples, messages of the ones refused)."""
        samples, bad = [], []
        for _ in range(MAX_PER_POLL):
            try:
                data = self.sock.recv(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:  # e.g. ICMP port unreachable reported on the socket
                bad.append(f"socket error {e.strerror}")
                break
            received = self.now()
            try:
                samples.extend(self.decode(data, received))
            except SampleError as e:
                bad.append(str(e))
        return samples, bad

    def decode(self, data: bytes, received: float) -> list[Sample]:
        return [parse_datagram(data, received)]

    def close(self) -> None:
        """Release the port."""
        self.sock.close()


class UdpReceiver(_DatagramReceiver):
    """UDP datagrams of one JSON object each (the module docstring of core.sensors)."""


class OscReceiver(_DatagramReceiver):
    """OSC over UDP: messages ``/sled/forces t sl sr kl kr [extra ...]`` (bundles too)."""

    transport = "osc"

    def decode(self, data: bytes, received: float) -> list[Sample]:
        from pythonosc.osc_packet import OscPacket, ParseError

        try:
            packet = OscPacket(data)
        except ParseError as e:
            raise SampleError(f"not an OSC packet ({e})") from None
        out = []
        for timed in packet.messages:
            msg = timed.message
            if msg.address != OSC_ADDRESS:
                raise SampleError(f"OSC address {msg.address!r}, expected {OSC_ADDRESS!r}")
            params = list(msg.params)
            if not params:
                raise SampleError("OSC message without a time")
            out.append(sample_from_values(params[0], params[1:], received))
        return out


class LslReceiver:
    """An LSL inlet of the stream ``name`` (4 channels in :data:`CHANNELS` order).

    The stream is resolved in a background thread (so the loop never waits for it) and the
    inlet recovers by itself when the outlet comes back; timestamps are mapped to this
    machine's LSL clock (``proc_clocksync``), so ``now`` is ``pylsl.local_clock``.
    """

    transport = "lsl"

    def __init__(self, name: str = DEFAULT_LSL_NAME, retry: float = 1.0) -> None:
        import pylsl

        self.pylsl, self.name, self.retry = pylsl, name, retry
        self.now = pylsl.local_clock
        self.inlet: Any = None
        self.problem = ""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._resolve, daemon=True, name=f"lsl {name}")
        self._thread.start()

    @property
    def where(self) -> str:
        return f"lsl {self.name}"

    def _resolve(self) -> None:
        pylsl = self.pylsl
        while not self._stop.is_set():
            found = pylsl.resolve_byprop("name", self.name, 1, self.retry)
            if not found:
                continue
            info = found[0]
            n = info.channel_count()
            if n < len(CHANNELS):
                self.problem = (
                    f"LSL stream {self.name!r} has {n} channels, needs {len(CHANNELS)} "
                    f"({', '.join(CHANNELS)})"
                )
                self._stop.wait(self.retry)
                continue
            flags = pylsl.proc_clocksync | pylsl.proc_threadsafe
            self.inlet = pylsl.StreamInlet(info, recover=True, processing_flags=flags)
            return

    def poll(self) -> Polled:
        """The inlet's buffered samples (none before the stream is found)."""
        if self.problem:
            problem, self.problem = self.problem, ""
            return [], [problem]
        if self.inlet is None:
            return [], []
        try:
            chunk, stamps = self.inlet.pull_chunk(timeout=0.0, max_samples=MAX_PER_POLL)
        except Exception as e:  # noqa: BLE001 - pylsl's LostError and friends: report, go on
            return [], [f"LSL: {e}"]
        received = self.now()
        samples, bad = [], []
        for values, ts in zip(chunk, stamps, strict=False):
            try:
                samples.append(sample_from_values(ts, values, received))
            except SampleError as e:
                bad.append(str(e))
        return samples, bad

    def close(self) -> None:
        """Stop looking for the stream; close the inlet."""
        self._stop.set()
        if self.inlet is not None:
            self.inlet.close_stream()


def open_receiver(config: SensorConfig) -> Any:
    """The receiver of a scene's (or the command line's) sensor settings."""
    if config.transport == "lsl":
        return LslReceiver(config.stream)
    cls = OscReceiver if config.transport == "osc" else UdpReceiver
    return cls(config.host, config.port)


class SensorInput:
    """Play's input source from a force-sensor stream (an
    :class:`~skeleton_exudyn.core.inputs.InputSource`).

    Each call drains the receiver, feeds the :class:`SensorLink` and returns its moments;
    ``name`` is the HUD's input label with the stream's health; ``frame_shown`` is called by
    the loop after each drawn frame (latency to the picture); ``input_stats`` joins the result.
    """

    def __init__(self, receiver: Any, link: SensorLink) -> None:
        self.receiver, self.link = receiver, link

    def __call__(self, t: float, state: SledState, diag: StepDiagnostics) -> tuple[float, float]:
        samples, bad = self.receiver.poll()
        now = self.receiver.now()
        for s in samples:
            self.link.feed(s)
        for reason in bad:
            self.link.refuse(now, reason)
        return self.link.step(self.receiver.now())

    @property
    def name(self) -> str:
        """``sensors <transport address>: <health>`` for the HUD."""
        return f"sensors {self.receiver.where}: {self.link.status(self.receiver.now())}"

    def frame_shown(self) -> None:
        """The loop drew a frame."""
        self.link.frame_shown(self.receiver.now())

    def reset(self) -> None:
        """A restarted attempt: the latency statistics start afresh."""
        self.link.reset_stats()

    warmed_up = reset  # the loop's first steps (compilation) are not counted either

    def input_stats(self) -> dict[str, Any]:
        """``input_latency_ms``, ``frame_latency_ms`` and ``sensor_stream`` of the result."""
        out = self.link.stats()
        out["sensor_stream"]["transport"] = self.receiver.where
        out["sensor_stream"]["mapping"] = self.link.mapping.source
        return out

    def close(self) -> None:
        """Release the receiver."""
        self.receiver.close()


def sensor_mapping(config: SensorConfig, params: Any) -> SensorMapping:
    """The calibration file's mapping, or the default mapping for the sled's ``b``."""
    if config.calibration:
        return read_calibration(config.calibration, params.m_alpha_max, params.m_hs_max)
    return default_mapping(params.b, params.m_alpha_max, params.m_hs_max)


def make_sensor_input(config: SensorConfig, mapping: SensorMapping) -> SensorInput:
    """A :class:`SensorInput` listening as ``config`` says, steering with ``mapping``."""
    link = SensorLink(mapping, stall_after=config.stall_after, decay=config.decay)
    return SensorInput(open_receiver(config), link)
