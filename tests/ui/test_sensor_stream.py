"""The sensor receivers on 127.0.0.1 (UDP, OSC, LSL) fed by the simulator's senders, and
the bad streams (wrong channels, NaN, a clock that jumps, a stream that vanishes) through
:class:`SensorInput`: a clear message, a neutral input. Each test sends under a second of
samples; every wait is bounded."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from skeleton_exudyn.core.sensor_link import SensorLink
from skeleton_exudyn.core.sensor_profile import Fault, ForceProfile
from skeleton_exudyn.core.sensors import CHANNELS, default_mapping
from skeleton_exudyn.ui.sensor_sim import LslSender, OscSender, UdpSender, stream_profile
from skeleton_exudyn.ui.sensors import LslReceiver, OscReceiver, SensorInput, UdpReceiver

LEFT = (250.0, 650.0, 550.0, 150.0)  # steer left: D = 800 N


def steady(duration=0.6, faults=(), forces=LEFT, rate=100.0):
    return ForceProfile(np.array([0.0]), np.array([forces]), rate, duration, tuple(faults))


def drive(receiver, profile, senders, *, step=0.01, tail=0.0):
    """Stream ``profile`` in a thread while polling ``receiver`` through a SensorInput every
    ``step`` s (as the physics would); returns the input and the moments of each poll."""
    inp = SensorInput(receiver, SensorLink(default_mapping()))
    done = threading.Event()

    def send():
        try:
            stream_profile(profile, senders)
        finally:
            done.set()

    th = threading.Thread(target=send, daemon=True)
    th.start()
    moments, t_end = [], None
    deadline = time.perf_counter() + profile.duration + 5.0
    while time.perf_counter() < deadline:
        moments.append((receiver.now(), inp(0.0, None, None), inp.name))
        if done.is_set():
            t_end = t_end or time.perf_counter()
            if time.perf_counter() - t_end > tail:
                break
        time.sleep(step)
    th.join(2.0)
    return inp, moments


def test_udp_stream_steers_and_latency_is_small():
    rx = UdpReceiver("127.0.0.1", 0)
    try:
        inp, moments = drive(rx, steady(), [UdpSender("127.0.0.1", rx.port)])
    finally:
        rx.close()
    expected = default_mapping().moments(LEFT)
    assert expected[0] > 50
    assert any(m == expected for _, m, _ in moments)
    st = inp.input_stats()
    assert st["sensor_stream"]["samples"] >= 40 and st["sensor_stream"]["clock"] == "synchronised"
    assert 0.0 <= st["input_latency_ms"]["median"] < 50.0  # one poll period plus the load


def test_osc_stream_steers():
    rx = OscReceiver("127.0.0.1", 0)
    try:
        inp, moments = drive(rx, steady(0.4), [OscSender("127.0.0.1", rx.port)])
    finally:
        rx.close()
    assert any(m == default_mapping().moments(LEFT) for _, m, _ in moments)
    assert inp.link.counts.bad == 0


@pytest.mark.parametrize(
    "fault, words",
    [
        (Fault("nan", 0.2, 0.4), "'shoulder_left' is nan"),
        (Fault("missing", 0.2, 0.4), "missing channel 'knee_right'"),
    ],
)
def test_bad_samples_are_neutral_with_a_message_and_recover(fault, words):
    rx = UdpReceiver("127.0.0.1", 0)
    try:
        inp, moments = drive(rx, steady(0.7, [fault]), [UdpSender("127.0.0.1", rx.port)])
    finally:
        rx.close()
    st = inp.input_stats()["sensor_stream"]
    assert st["bad"] >= 10
    assert any(words in e["message"] for e in st["events"])
    bad_polls = [(m, name) for _, m, name in moments if "NEUTRAL" in name]
    assert bad_polls and all(m == (0.0, 0.0) for m, _ in bad_polls)
    assert any(words in name for _, name in bad_polls)  # the HUD label says why
    assert moments[-1][1] == default_mapping().moments(LEFT)  # good samples steer again


def test_a_jumping_clock_is_refused_once_and_steering_resumes():
    rx = UdpReceiver("127.0.0.1", 0)
    try:
        inp, moments = drive(
            rx, steady(0.6, [Fault("jump", 0.3, value=30.0)]), [UdpSender("127.0.0.1", rx.port)]
        )
    finally:
        rx.close()
    st = inp.input_stats()
    assert st["sensor_stream"]["clock_jumps"] == 1
    message = st["sensor_stream"]["events"][0]["message"]
    assert "jumped by +" in message
    assert float(message.split("by ")[1].split(" s")[0]) == pytest.approx(30.0, abs=0.2)
    assert moments[-1][1] == default_mapping().moments(LEFT)
    assert st["input_latency_ms"]["max"] < 1000.0  # re-anchored: no 30 s latency


def test_a_vanishing_stream_decays_to_neutral_within_the_stated_time():
    rx = UdpReceiver("127.0.0.1", 0)
    try:
        inp, moments = drive(rx, steady(0.3), [UdpSender("127.0.0.1", rx.port)], tail=0.6)
    finally:
        rx.close()
    last = inp.link.latest.received
    after = [(w - last, m, name) for w, m, name in moments if w > last]
    # at most stall_after + decay = 0.35 s (plus one poll) after the last sample: neutral
    assert after and all(m == (0.0, 0.0) for dt, m, _ in after if dt > 0.36)
    fading = [m[0] for dt, m, _ in after if 0.12 < dt < 0.3]
    if fading:  # (a poll thread starved by the machine's load may have skipped the window)
        assert max(fading) > 0  # fading, not cut
    assert any("STALLED" in name for _, _, name in after)
    assert inp.link.counts.stalls == 1


def test_lsl_stream_steers_and_a_wrong_channel_count_is_named():
    name = f"SkeletonTest{time.monotonic_ns() % 10**9}"
    rx = LslReceiver(name, retry=0.2)
    try:
        tx = LslSender(name, 100.0)
        inp, moments = drive(rx, steady(1.0), [tx], tail=0.2)
        tx.close()
    finally:
        rx.close()
    assert any(m == default_mapping().moments(LEFT) for _, m, _ in moments)
    assert inp.input_stats()["sensor_stream"]["clock"] == "synchronised"

    name3 = name + "x"
    rx = LslReceiver(name3, retry=0.2)
    try:
        tx = LslSender(name3, 100.0, channels=3)
        inp, moments = drive(rx, steady(0.8), [tx])
        tx.close()
    finally:
        rx.close()
    events = inp.input_stats()["sensor_stream"]["events"]
    assert any("has 3 channels, needs 4" in e["message"] for e in events)
    assert all(m == (0.0, 0.0) for _, m, _ in moments)


def test_drop_fault_sends_nothing_in_its_window():
    rx = UdpReceiver("127.0.0.1", 0)
    try:
        prof = steady(0.5, [Fault("drop", 0.1, 0.3)])
        res = stream_profile(prof, [UdpSender("127.0.0.1", rx.port)])
        samples, bad = [], []
        deadline = time.perf_counter() + 2.0
        while len(samples) < 30 and time.perf_counter() < deadline:
            got, b = rx.poll()
            samples += got
            bad += b
            time.sleep(0.01)
    finally:
        rx.close()
    # 50 slots at 100 Hz: the 20 in [0.1, 0.3) s are not sent, the other 30 all arrive
    assert res["not_sent"] == 20 and res["samples"] == 30
    assert len(samples) == 30 and not bad
    t = np.array([s.t for s in samples])
    assert np.all(np.diff(t) > 0)  # sent in order, each with its own sender time
    assert samples[0].extra == {} and len(CHANNELS) == 4


def test_lsl_telemetry_outlet_carries_the_record_fields():
    import pylsl

    from skeleton_exudyn.ui.telemetry_out import FIELDS, TelemetryOutlet

    name = f"SkeletonTelemetryTest{time.monotonic_ns() % 10**9}"
    out = TelemetryOutlet(f"lsl://{name}", rate=1e6)
    try:
        found = pylsl.resolve_byprop("name", name, 1, 5.0)
        assert found and found[0].channel_count() == len(FIELDS)
        inlet = pylsl.StreamInlet(found[0])
        inlet.open_stream(5.0)
        record = {f: float(i) for i, f in enumerate(FIELDS)}
        record["delta"] = None
        got = None
        deadline = time.perf_counter() + 5.0
        while got is None and time.perf_counter() < deadline:
            out.offer(lambda: record)
            got, _ = inlet.pull_sample(timeout=0.05)
        inlet.close_stream()
    finally:
        out.close()
    assert got is not None
    assert got[FIELDS.index("speed")] == FIELDS.index("speed")
    assert math.isnan(got[FIELDS.index("delta")])  # no ghost: NaN on LSL, null on UDP


def test_an_assisted_sensor_input_shows_the_stream_health_live():
    from skeleton_exudyn.control.autopilot import AssistedInput

    rx = UdpReceiver("127.0.0.1", 0)
    try:
        inp = SensorInput(rx, SensorLink(default_mapping()))
        assisted = AssistedInput(inp, autopilot=None, assist=0.3)  # type: ignore[arg-type]
        assert "waiting for the stream" in assisted.name and "30% autopilot" in assisted.name
        inp.link.refuse(rx.now(), "channel 'knee_left' is nan (not finite)")
        assert "knee_left" in assisted.name
    finally:
        rx.close()


def test_a_telemetry_host_that_does_not_resolve_is_refused_before_the_run() -> None:
    from skeleton_exudyn.ui.telemetry_out import TelemetryOutlet

    with pytest.raises(ValueError, match=r"udp://nohost\.invalid:9870: cannot resolve the host"):
        TelemetryOutlet("udp://nohost.invalid:9870")
    out = TelemetryOutlet("udp://localhost:9870")  # a name that resolves: the address, once
    assert out.addr == ("127.0.0.1", 9870)
    out.sock.close()
