"""The manager side of the farm (runs in the service): scheduling and the worker-facing
dispatch, job submission and asset checks, frame assembly, outputs, progress, metrics."""
