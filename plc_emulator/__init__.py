"""A Siemens-style soft-PLC: scan-cycle runtime, process image, S7 and OPC UA servers.

It imports nothing of ``cosim``: it is a server, and ``cosim`` holds the client.
"""
