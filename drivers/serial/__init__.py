"""The serial backend: a CRC-checked line protocol (docs/serial-protocol.md) over pyserial."""
