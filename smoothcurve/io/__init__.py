"""Files in and out: the TOML problem format, reading and writing with clear errors."""
