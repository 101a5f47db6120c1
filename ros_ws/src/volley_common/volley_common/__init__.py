"""What every node of the volley cell shares (DESIGN.md §3): ``node_runtime`` (QoS, parameter
declaration, real-time scheduling through ``realtime``, start-up and shutdown) and the typed
contracts of the messages between nodes, one module each with its encode/decode and rules:
``hit_request`` (/<robot>/hit_request) and ``trajectory_status`` (/<robot>/trajectory_status).
"""
