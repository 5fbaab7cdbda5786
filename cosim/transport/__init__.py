"""Transports of participants: the zenoh client (RemoteParticipant) and server (`cosim serve`).

``local`` participants need no transport (the master calls them directly); ``zenoh`` ones are
reached through :class:`cosim.transport.zenoh_client.RemoteParticipant`, which talks to a
:class:`cosim.transport.zenoh_server.ParticipantServer` in another process or on another host.
"""
