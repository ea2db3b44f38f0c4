"""Built-in models, shipped as TOML files (see derive.loader for the format)."""
