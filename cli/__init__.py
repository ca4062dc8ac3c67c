"""The polstd command line (installed as the package ``polstd_cli``)."""
