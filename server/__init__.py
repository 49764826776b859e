"""Server side of dapper (FastAPI). Arrives with the platform issue; it never trains."""
