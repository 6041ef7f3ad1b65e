"""Reading and writing the wire formats of FORMATS.md (dicts and files <-> core dataclasses)."""
