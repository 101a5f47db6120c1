"""The integration tests' fixture ``ros_graph`` comes from the pytest plugin the workspace
installs (volley_bringup.testing, entry point ``pytest11``); nothing else is shared here."""
