"""The hand: the project's Barrett BH8-280 description and a batched, differentiable `HandModel`.

`load_hand(cfg.hand)` builds a `HandModel` from a hand config (`conf/hand/*.yaml`), `cached_hand(cfg.hand)`
the one instance of that config in this process;
`draw_hand` / `save_hand_picture` (in `fingan.hand.draw`) draw it with matplotlib (imported when drawing).
"""

from .draw import draw_hand, save_hand_picture
from .model import Finger, HandModel, cached_hand, hand_description_sha256, load_hand, resolve_urdf

__all__ = [
    "Finger",
    "HandModel",
    "cached_hand",
    "hand_description_sha256",
    "load_hand",
    "resolve_urdf",
    "draw_hand",
    "save_hand_picture",
]
