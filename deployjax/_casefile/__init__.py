"""Case files: the TOML schema, validation with messages that name the key, reading and writing, measurement records."""
