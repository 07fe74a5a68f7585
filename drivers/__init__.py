"""The hardware boundary: one driver interface, a simulated CTS, serial and CAN backends."""
