"""The help text of the `--driver` grammar (drivers.uri parses it); imports nothing."""

DRIVER_HELP = (
    "sim (default), sim:SCALE (clock SCALE times faster), sim:inf (no waiting), "
    "serial:PORT (device path or pyserial URL, e.g. socket://127.0.0.1:7000), "
    "can:INTERFACE:CHANNEL (any python-can interface, e.g. can:socketcan:can0)"
)
