"""The worker side of the farm (runs on render machines, holds no database credentials):
the agent that talks to the manager over HTTP, and the render subprocess it drives."""
