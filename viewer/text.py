"""Names from a request (robots, links, joints) as the viewer shows them: never as markup.

A URDF robot's names are the request's text. viser renders GUI labels and the summary's
markdown in the browser, and the offline HTML puts the robot's name in its title: each
gets the name escaped here, so ``<script>`` shows as text and never runs or formats.
"""

from __future__ import annotations

import html
import re

_MARKDOWN = re.compile(r"([\\`*_{}\[\]()#+\-.!|~>])")


def escape_label(name) -> str:
    """A name as plain text for a GUI label or an HTML page: HTML special characters escaped."""
    return html.escape(str(name), quote=True).replace("\n", " ")


def escape_markdown(name) -> str:
    """A name for viser's markdown: HTML escaped, then markdown punctuation backslashed."""
    return _MARKDOWN.sub(r"\\\1", escape_label(name))
