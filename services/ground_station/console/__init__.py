"""The operator's console: who may use the dashboard, and mission control from it.

`operators` (the operators file and its password KDF), `sessions` (logins, expiry, CSRF,
one-time tokens, the failed-login limiter), `preflight` (the go/no-go interface the start
checks), `control` (the mission-control state machine) are pure; `desk` wires control to the
mesh and the recording, `routes` to the HTTP server.
"""
