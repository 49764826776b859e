"""Offscreen rendering of rollouts to browser-playable WebM clips."""

from trainer.render.video import render_clip

__all__ = ["render_clip"]
