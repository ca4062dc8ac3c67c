"""The test session cannot reach the network, and astropy stays offline."""

import socket

import pytest
from astropy.utils import iers
from pytest_socket import SocketBlockedError, SocketConnectBlockedError


def test_sockets_to_the_outside_are_refused():
    with pytest.raises((SocketBlockedError, SocketConnectBlockedError)):
        socket.create_connection(("192.0.2.1", 80), timeout=1)


def test_astropy_does_not_download():
    assert iers.conf.auto_download is False
    assert iers.conf.auto_max_age is None


def test_an_api_message_names_the_requests_fields_not_the_cli_options():
    from polstd.errors import as_request_fields

    assert as_request_fields("re-ingest, or give --allow-uncalibrated") == (
        're-ingest, or give the field "allow_uncalibrated"'
    )
    quoted = "save one with 'polstd select --save NAME'"  # a command to run stays as it is
    assert as_request_fields(quoted) == quoted
