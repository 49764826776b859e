"""Annotator page templates and static assets. Arrives with the labeling-page issue."""
