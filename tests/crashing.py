"""A rendering-worker task that dies like a segfaulting GL driver (for the render pool's test; a
module of its own so that spawned workers can import it by name)."""

import os


def die(*_args):
    os._exit(1)
