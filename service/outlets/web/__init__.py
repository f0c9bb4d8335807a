"""The web outlet: FastAPI REST + websocket over the hub, and the dashboard."""
