"""The one error type of robovac_mapping, so callers can catch every bad input at once.

It subclasses ValueError: every fault it reports is a value (a parameter, a reading, a
pose, a file's contents) that cannot describe the robot, its sensors or a map.
"""


class MappingError(ValueError):
    """A mapping parameter, reading, pose or map file that cannot be used; the message
    names the parameter (or file) and the bad value."""
