# The edge server (HTTP API, scheduling, metrics) arrives with issue 6.
