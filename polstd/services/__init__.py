"""Services: the functions the command line calls.

Each takes an open Session (from :func:`polstd.db.session_scope`) where it
needs the catalog, combines repository queries with the pure modules, and
returns plain data; none prints.
"""
