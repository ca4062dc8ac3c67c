"""polstd's Alembic migrations (installed as the package ``polstd_migrations``)."""
