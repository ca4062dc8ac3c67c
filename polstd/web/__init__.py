"""``polstd serve``: the team's catalog and planning service (HTTP API, web pages, accounts, jobs).

The service is a client of :mod:`polstd.services`, as the command line is: the API returns the objects the
CLI prints with ``--json``, and jobs run the same use cases on the execution backend (:mod:`polstd.execution`).
:func:`create_app` builds the ASGI application; nothing here runs at import time.
"""

from polstd.web.settings import ServiceSettings


def create_app(settings: ServiceSettings):
    """The ASGI application (FastAPI) of ``settings``."""
    from polstd.web.app import build_app

    return build_app(settings)


def app_from_environment():
    """The ASGI application of the settings in the environment: the factory each server process of
    ``polstd serve --processes N`` builds its application with (:meth:`ServiceSettings.from_environment`)."""
    from polstd.web.app import configure_server_process

    configure_server_process()
    return create_app(ServiceSettings.from_environment())


__all__ = ["ServiceSettings", "app_from_environment", "create_app"]
