"""The decision experiments and what they are made of: trials, perception, policies, statistics."""
