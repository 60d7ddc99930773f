"""BagError, in a module of its own so that commands can name it without importing mcap and rosbags."""


class BagError(ValueError):
    """A bag that cannot be read or written: the message names the file and the position."""
