"""Language instructions from templates over an object's name and colour."""

from __future__ import annotations

import numpy as np

from craft_ros.catalog import get_object

TEMPLATES: tuple[str, ...] = (
    "pick up the {label} and put it in the box",
    "put the {label} into the box",
    "place the {colour} {noun} in the tray",
    "grab the {label} and drop it into the box",
    "move the {colour} {noun} to the box",
    "pick the {label} up and place it in the tray",
)


def instruction_for(target: str, rng: np.random.Generator) -> str:
    """One templated instruction naming the target by colour and noun."""
    obj = get_object(target)
    template = TEMPLATES[int(rng.integers(len(TEMPLATES)))]
    return template.format(label=obj.label, colour=obj.colour, noun=obj.noun)
