"""The page at ``/``: plain HTML, CSS and JavaScript (no build step, no external CDN).

A package only so that the wheel ships these files as package data; ``DIR`` is where they
are wherever the install put them.
"""

from pathlib import Path

DIR = Path(__file__).resolve().parent
