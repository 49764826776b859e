"""The buttons an annotator presses and the canonical label each means, both ways round.

A query shows x on the left or the right (``left_is_x``); the stored label is always y = P(x preferred over i).
``canonical_label`` turns a press into y, ``choice_for`` turns a scripted annotator's y back into the press.
"""

from __future__ import annotations

CHOICES = ("left", "right", "cant_decide")


def canonical_label(choice: str, left_is_x: bool) -> float:
    """y = P(x preferred over i) from the side the annotator picked."""
    if choice == "cant_decide":
        return 0.5
    picked_left = choice == "left"
    return 1.0 if picked_left == left_is_x else 0.0


def choice_for(y: float, left_is_x: bool) -> str:
    """The button a scripted annotator presses to give label y on a query shown with this side mapping."""
    if y == 0.5:
        return "cant_decide"
    return "left" if (y == 1.0) == left_is_x else "right"
