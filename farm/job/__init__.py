"""What a job is, on both sides of the wire: the spec a user submits, how it is cut into
tasks, its Open Job Description form, and the bundle its stage travels in."""
