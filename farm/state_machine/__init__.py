"""Every state change of a job, task, worker or frame assembly, one function per
transition (Flamenco's task state machine); the manager and the API call these and never
write a state themselves."""
