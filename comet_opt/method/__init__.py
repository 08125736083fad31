"""The CoMet method on one scene (SPEC §2-6): groups, cohesion, freezing zones, the one scene
pipeline that builds the CoMet and Frozone deviation problems, and Proposition 1."""
