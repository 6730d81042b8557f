"""REST and WebSocket API of the console: one router per resource."""
