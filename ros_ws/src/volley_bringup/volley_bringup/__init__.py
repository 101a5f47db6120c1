"""Cell orchestration of the volley cell: node specs, process groups, the `volley` command."""
