"""The farm's persistent store (manager side): tables, engine and sessions, the Alembic
migrations, the read-side queries and the API tokens."""
