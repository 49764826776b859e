"""Server side of dapper (FastAPI): the REST API, the label page and the dashboard. It never trains: it meets the
worker in the database and the media folder."""
