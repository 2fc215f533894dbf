"""Sensor stream addresses (``--udp``, ``--sensor-udp``, ``--osc`` HOST:PORT) are checked
once, before a stream opens: a host that does not resolve was ``skeleton: error: Name or
service not known`` (neither option nor host named), a bad port did not name the text."""

from __future__ import annotations

import pytest

from skeleton_exudyn.ui.sensors import parse_address


def test_a_host_that_does_not_resolve_is_named() -> None:
    with pytest.raises(ValueError, match=r"nohost\.invalid:9: cannot resolve the host 'nohost"):
        parse_address("nohost.invalid:9")


@pytest.mark.parametrize("text", [":99999", "0", "h:-1"])
def test_a_bad_port_names_the_text(text: str) -> None:
    with pytest.raises(ValueError, match=rf"^{text}: expected a port in 1\.\.65535"):
        parse_address(text)


def test_good_addresses() -> None:
    assert parse_address("9000") == ("0.0.0.0", 9000)
    assert parse_address("127.0.0.1:9000", "x") == ("127.0.0.1", 9000)
    assert parse_address("localhost:5", "127.0.0.1") == ("localhost", 5)
