"""The simulator's port probe: TIME_WAIT ports are usable, listened-on ports are not."""

from __future__ import annotations

import socket

from gcs.station.flown import free_port_base, ports_free


def _listening() -> socket.socket:
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    return srv


def test_a_port_somebody_listens_on_is_not_free() -> None:
    with _listening() as srv:
        assert not ports_free([srv.getsockname()[1]])


def test_a_port_left_in_time_wait_by_an_earlier_run_is_free() -> None:
    srv = _listening()
    port = srv.getsockname()[1]
    client = socket.create_connection(("127.0.0.1", port))
    conn, _ = srv.accept()
    conn.close()  # the server side closes first: its end of the connection sits in TIME_WAIT
    client.recv(1)
    client.close()
    srv.close()
    with socket.socket() as plain:  # without SO_REUSEADDR the port still looks taken
        try:
            plain.bind(("127.0.0.1", port))
            time_wait = False
        except OSError:
            time_wait = True
    assert time_wait, "the kernel did not keep the connection in TIME_WAIT"
    assert ports_free([port])


def test_free_port_base_gives_ports_the_simulator_can_listen_on() -> None:
    base = free_port_base(5)
    assert base >= 40000 and base + 40 < 60000
    assert ports_free([base + 10 * i for i in range(5)])
