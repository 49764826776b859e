"""The pages people use: the annotator's labeling page, the researcher's dashboard and experiment form.

Jinja2 templates and plain JS/CSS, all shipped in this package so that the app works offline (no CDN)."""

from pathlib import Path

TEMPLATES = Path(__file__).parent / "templates"
STATIC = Path(__file__).parent / "static"
