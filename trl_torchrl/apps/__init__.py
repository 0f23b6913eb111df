"""Command-line tools on top of the library: they may import any layer; nothing in the library imports them."""
