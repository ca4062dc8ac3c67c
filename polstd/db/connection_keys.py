"""What the engine and the locks agree on about a connection: the SQLite busy timeout and the ``connection.info``
keys (here, apart from both, so that neither imports the other)."""

#: How long a SQLite statement waits for another writer's lock (ms).
SQLITE_BUSY_TIMEOUT_MS = 30_000

#: ``connection.info`` key naming how the next SQLite transaction begins (``BEGIN IMMEDIATE`` / ``EXCLUSIVE``
#: take the write lock at once: writers and the migrations use it).  It applies to one ``BEGIN`` only: the
#: pool hands the same driver connection to the next unit of work, which may be a reader.
SQLITE_BEGIN = "polstd_sqlite_begin"

#: ``connection.info`` key set while a read-only unit of work holds the connection: a write it tries is a
#: programming error, refused by the database, not a read-only file to tell the user about.
READ_ONLY_UNIT = "polstd_read_only_unit"
