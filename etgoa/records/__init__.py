"""A run's record as one MCAP file (docs/records.md): the feed's channels and the raw MAVLink
frames of every link, readable by Foxglove, Lichtblick, the `mcap` library and `etgoa replay`.

`mcap` comes with the `records` extra: the companion never needs it, only the tools do.
"""
