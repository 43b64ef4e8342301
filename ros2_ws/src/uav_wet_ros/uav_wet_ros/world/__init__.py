"""The world node's parts, free of node plumbing: its commands (readers and checks), the slot
timing (lockstep, realtime) and the display messages."""
