"""`etgoa dashboard`: the fleet's live web page (fleet state, HTTP/SSE server, command; docs/dashboard.md)."""
