"""The CAN backend: the protocol in cts.dbc, encoded with cantools, carried by python-can."""
