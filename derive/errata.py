"""Placeholder; replaced below."""


def render_table() -> str:
    return "# Printed vs derived\n\n(pending)\n"
